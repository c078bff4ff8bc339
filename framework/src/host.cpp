#include "bayesid/host.hpp"

#include <fmt/format.h>

#include <Eigen/Core>

#include "bayesid/error.hpp"
#include "bayesid/registry.hpp"

namespace bayesid {

namespace {

// Eigen keeps its cache sizes (read by every matrix product) in lazily initialised
// statics: set them when the library loads, so the first runs of several host threads do
// not initialise them concurrently (helgrind flagged exactly that).
[[maybe_unused]] const bool eigen_ready = [] {
  Eigen::initParallel();
  return Eigen::l1CacheSize() > 0;
}();

std::shared_ptr<Registry> load(std::vector<std::filesystem::path> folders, PluginReport* report,
                               std::vector<PluginProblem> problems) {
  auto registry = std::make_shared<Registry>();
  for (auto& p : registry->load_path_reporting(folders)) problems.push_back({std::move(p.file), std::move(p.reason)});
  if (report) {
    PluginReport r;
    for (const auto& f : folders) r.folders.push_back(f.string());
    for (const auto& p : registry->loaded()) r.plugins.push_back(p.file);
    for (const auto& s : registry->skipped()) r.skipped.push_back({s.file, s.reason});
    r.problems = std::move(problems);
    *report = std::move(r);
  }
  return registry;
}

}  // namespace

std::shared_ptr<Registry> make_registry(PluginReport* report) {
  std::vector<PluginProblem> problems;
  std::vector<std::filesystem::path> folders;
  try {
    folders = Registry::default_search_path();
  } catch (const Error& e) {
    // A BAYESID_PLUGIN_PATH entry that names nothing: reported; the folder beside the
    // library and the good entries still load.
    problems.push_back({"BAYESID_PLUGIN_PATH", e.what()});
    folders = {Registry::builtin_plugin_folder()};
    if (const char* env = std::getenv("BAYESID_PLUGIN_PATH")) {
      std::string item;
      for (const char* c = env;; ++c) {
        if (*c == ':' || *c == '\0') {
          std::error_code ec;
          if (!item.empty() && std::filesystem::is_directory(item, ec)) folders.emplace_back(item);
          item.clear();
          if (*c == '\0') break;
        } else {
          item += *c;
        }
      }
    }
  }
  return load(std::move(folders), report, std::move(problems));
}

std::shared_ptr<Registry> make_registry(const std::vector<std::filesystem::path>& folders, PluginReport* report) {
  return load(folders, report, {});
}

}  // namespace bayesid
