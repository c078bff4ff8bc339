// The plugin search path with its problems reported instead of thrown (registry.cpp):
// Registry::default_search_path() throws the first; make_registry (host.cpp) lists them all.
#pragma once

#include <filesystem>
#include <vector>

#include "bayesid/host.hpp"

namespace bayesid::detail {

/// The folder beside libbayesid.so, then every usable BAYESID_PLUGIN_PATH entry. An entry
/// that does not exist or is not a folder is thrown as a PluginError when `problems` is
/// null, else appended to it (and left out).
[[nodiscard]] std::vector<std::filesystem::path> search_path(std::vector<PluginProblem>* problems);

}  // namespace bayesid::detail
