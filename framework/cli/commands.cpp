#include "commands.hpp"

#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/io.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <charconv>
#include <iostream>
#include <limits>

#include "cli.hpp"

namespace bayesid::cli {

namespace {

const std::vector<Command>& commands();

po::variables_map parse(const Command& cmd, const std::vector<std::string>& args) {
  po::variables_map vm;
  try {
    // No guessing of abbreviated options: `online --out r.json` must not become --output.
    const int style = po::command_line_style::default_style & ~po::command_line_style::allow_guessing;
    po::store(po::command_line_parser(args).options(cmd.options()).positional(cmd.positional()).style(style).run(), vm);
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
               "exit codes: 0 ok, 1 internal error (a bug), 2 usage or spec error, 3 data error, 4 plugin error,\n"
               "  5 numerical error, 6 output error (a result not written: a file or folder that would be lost,\n"
               "  a write that failed, standard output that failed), 7 out of memory;\n"
               "  study: 8 completed with failed runs, 9 interrupted or incomplete.\n";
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
      study_command(),
      plot_command(),
      check_command(),
      robot_command(),
      online_command(),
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

// "fit, explain, ..., help": the names of commands(), so the messages cannot go stale.
std::string command_names() {
  std::string names;
  for (const auto& c : commands()) names += (names.empty() ? "" : ", ") + c.name;
  return names;
}

int dispatch(const std::vector<std::string>& args) {
  if (args.empty())
    throw UsageError(fmt::format("no command given (commands: {}; see 'bayesid help')", command_names()));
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
  throw UsageError(fmt::format("unknown command '{}' (commands: {})", first, command_names()));
}

}  // namespace

std::uint64_t parse_seed(const std::string& text) {
  std::uint64_t seed = 0;
  const char* first = text.data();
  const char* last = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(first, last, seed);
  if (text.empty() || text.front() == '-' || text.front() == '+' || ec != std::errc() || ptr != last)
    throw UsageError(fmt::format("--seed must be an integer from 0 to {}, got '{}'",
                                 std::numeric_limits<std::uint64_t>::max(), text));
  return seed;
}

int run(const std::vector<std::string>& args) {
  // Every error is one report on stderr (one line; a spec error adds its spec and caret
  // lines), and every command's standard output is checked before it reports success.
  try {
    const int code = dispatch(args);
    check_stdout();
    return code;
  } catch (const Error& e) {
    try {
      std::cout.flush();
    } catch (...) {
    }
    std::cerr << e.report() << "\n";
    return static_cast<int>(e.exit_code());
  } catch (const std::bad_alloc&) {
    std::cerr << "resource error: out of memory (the model or the data are too large for this machine's memory; "
                 "try a shorter model or record)\n";
    return static_cast<int>(ExitCode::resources);
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << escape_control(e.what()) << " (please report it)\n";
    return static_cast<int>(ExitCode::internal);
  }
}

}  // namespace bayesid::cli
