// Internal to the bayesid command: one Command per subcommand, each defined in its
// own file (fit.cpp, plugins.cpp, simulate.cpp, ...) and listed in commands.cpp.
#pragma once

#include <boost/program_options.hpp>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace bayesid::cli {

namespace po = boost::program_options;

struct Command {
  std::string name;
  std::string usage;
  std::string summary;
  std::function<po::options_description()> options;
  std::function<po::positional_options_description()> positional;
  std::function<int(const po::variables_map&)> action;
};

inline po::positional_options_description no_positional() { return {}; }

/// One positional argument bound to the option `name`.
inline po::positional_options_description one_positional(const char* name) {
  po::positional_options_description p;
  p.add(name, 1);
  return p;
}

/// The value of a --seed option: a decimal integer in [0, 2^64); anything else
/// (a sign, "-1", "1e3", overflow) is a UsageError. Declare the option as a string.
std::uint64_t parse_seed(const std::string& text);

/// --input and --output: each column chosen once (a UsageError otherwise), checked before
/// any data are read. fit, online and explain share it.
void check_columns(const std::vector<std::string>& inputs, const std::vector<std::string>& outputs);

Command fit_command();
Command explain_command();
Command plugins_command();
Command simulate_command();
Command study_command();
Command plot_command();
Command check_command();
Command robot_command();
Command online_command();

}  // namespace bayesid::cli
