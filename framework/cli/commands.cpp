#include "commands.hpp"

#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace {

const std::vector<Command>& commands();

po::variables_map parse(const Command& cmd, const std::vector<std::string>& args) {
  po::variables_map vm;
  try {
    po::store(po::command_line_parser(args).options(cmd.options()).positional(cmd.positional()).run(), vm);
    po::notify(vm);
  } catch (const po::error& e) {
    throw UsageError(fmt::format("{} (see 'bayesid help {}')", e.what(), cmd.name));
  }
  return vm;
}

// --- help ---------------------------------------------------------------------

void print_overview() {
  std::cout << fmt::format(
      "bayesid {} — Bayesian (kernel-based) system identification\n\n"
      "usage: bayesid COMMAND [OPTIONS]\n\ncommands:\n",
      version());
  for (const auto& c : commands()) std::cout << fmt::format("  {:<10} {}\n", c.name, c.summary);
  std::cout << "\n'bayesid help COMMAND' describes a command; 'bayesid plugins' lists the components a spec can use.\n"
               "exit codes: 0 ok, 2 usage or spec error, 3 data error, 4 plugin error, 5 numerical error.\n";
}

int help_command(const po::variables_map& vm) {
  if (!vm.count("command")) {
    print_overview();
    return 0;
  }
  const std::string name = vm["command"].as<std::string>();
  for (const auto& c : commands()) {
    if (c.name != name) continue;
    std::cout << fmt::format("usage: bayesid {}\n\n{}\n\n", c.usage, c.summary) << c.options();
    return 0;
  }
  throw UsageError(fmt::format("unknown command '{}' (see 'bayesid help')", name));
}

const std::vector<Command>& commands() {
  static const std::vector<Command> list = {
      fit_command(),
      explain_command(),
      plugins_command(),
      simulate_command(),
      check_command(),
      {"help", "help [COMMAND]", "describe the commands, or one of them",
       [] {
         po::options_description d("help options");
         d.add_options()("command", po::value<std::string>(), "a command");
         return d;
       },
       [] { return one_positional("command"); },
       help_command},
  };
  return list;
}

int dispatch(const std::vector<std::string>& args) {
  if (args.empty()) {
    print_overview();
    return static_cast<int>(ExitCode::usage);
  }
  const std::string& first = args.front();
  if (first == "--version" || first == "-V" || first == "version") {
    std::cout << fmt::format("bayesid {} (plugin API {})\n", version(), plugin_api_version);
    return 0;
  }
  if (first == "--help" || first == "-h") {
    print_overview();
    return 0;
  }
  for (const auto& c : commands()) {
    if (c.name != first) continue;
    const std::vector<std::string> rest(args.begin() + 1, args.end());
    for (const auto& a : rest)
      if (a == "--help" || a == "-h") {
        std::cout << fmt::format("usage: bayesid {}\n\n{}\n\n", c.usage, c.summary) << c.options();
        return 0;
      }
    return c.action(parse(c, rest));
  }
  throw UsageError(fmt::format("unknown command '{}' (commands: fit, explain, plugins, simulate, help)", first));
}

}  // namespace

int run(const std::vector<std::string>& args) {
  try {
    return dispatch(args);
  } catch (const Error& e) {
    std::cout.flush();
    std::cerr << e.report() << "\n";
    return static_cast<int>(e.exit_code());
  } catch (const std::bad_alloc&) {
    std::cerr << "error: out of memory\n";
    return static_cast<int>(ExitCode::numerical);
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << e.what() << " (please report it)\n";
    return static_cast<int>(ExitCode::internal);
  }
}

}  // namespace bayesid::cli
