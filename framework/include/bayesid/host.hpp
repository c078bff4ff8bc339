// bayesid — plugin loading for host programs (docs/embedding.md).
//
// Registry::instance() is the CLI's registry: loaded on first use, strict (a broken plugin
// on the path is an error). A host that wants to decide what happens owns its registry
// instead: make_registry loads every plugin it can and reports the rest.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace bayesid {

class Registry;

/// A file that was not loaded, and why.
struct PluginProblem {
  std::string file;
  std::string reason;
};

/// What make_registry found.
struct PluginReport {
  std::vector<std::string> folders;     ///< the folders searched, in order
  std::vector<std::string> plugins;     ///< the plugin files loaded
  std::vector<PluginProblem> problems;  ///< files (or BAYESID_PLUGIN_PATH entries) that failed
  std::vector<PluginProblem> skipped;   ///< `.so` files that are not bayesid plugins
  [[nodiscard]] bool ok() const noexcept { return problems.empty(); }
};

/// A registry the host owns, with the plugins of the default folders: the one beside
/// libbayesid.so, then those of BAYESID_PLUGIN_PATH. Nothing is thrown for a plugin (or a
/// path entry) that cannot be loaded: it is recorded in `report` and the others load. A
/// pipeline built from the returned pointer keeps the registry alive.
[[nodiscard]] std::shared_ptr<Registry> make_registry(PluginReport* report = nullptr);
/// The same, with the plugins of `folders` only (the environment is not read).
[[nodiscard]] std::shared_ptr<Registry> make_registry(const std::vector<std::filesystem::path>& folders,
                                                      PluginReport* report = nullptr);

/// The first held-out row of a validation split (RunOptions::validate_from): floor(fraction ·
/// samples), for `bayesid fit --split`, a study's split and the Python package alike. Throws
/// UsageError unless 0 < fraction < 1, DataError naming `source` when the split leaves no
/// row on one side.
[[nodiscard]] std::int64_t split_rows(double fraction, std::int64_t samples, const std::string& source);

}  // namespace bayesid
