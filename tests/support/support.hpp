// Helpers shared by bayesid's tests.
#pragma once

#include <doctest/doctest.h>

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace bayesid::test {

/// What a run of the real `bayesid` binary printed and returned.
struct CliResult {
  int code = -1;
  std::string out;
  std::string err;
};

/// Run the built `bayesid` CLI with `args`. `env` entries are set in the child
/// (an empty value unsets the variable); BAYESID_PLUGIN_PATH is unset unless given.
CliResult run_cli(const std::vector<std::string>& args, const std::map<std::string, std::string>& env = {});
/// Run any program the same way (for the installed CLI, cmake, ...).
CliResult run_program(const std::string& program, const std::vector<std::string>& args,
                      const std::map<std::string, std::string>& env = {});

/// A fresh, empty folder under the build tree, unique to the calling test.
std::filesystem::path temp_dir(const std::string& name);
std::string read_file(const std::filesystem::path& file);
void write_file(const std::filesystem::path& file, const std::string& text);

/// The real measured data folder (../shared/data), or nullopt when absent: tests
/// that need it skip with a message.
std::optional<std::filesystem::path> shared_data(const std::string& relative);

/// Paths of the build.
std::filesystem::path source_dir();
std::filesystem::path binary_dir();
std::filesystem::path plugin_build_dir();
std::filesystem::path fixture_dir();

/// Central finite-difference gradient of f at x with step h (relative to max(1, |x_i|)).
Eigen::VectorXd finite_difference(const std::function<double(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& x,
                                  double h = 1e-6);

}  // namespace bayesid::test
