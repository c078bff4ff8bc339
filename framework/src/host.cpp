#include "bayesid/host.hpp"

#include <fmt/format.h>

#include <Eigen/Core>
#include <cmath>

#include "bayesid/error.hpp"
#include "bayesid/registry.hpp"
#include "search_path.hpp"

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
  // A BAYESID_PLUGIN_PATH entry that names nothing is reported; the folder beside the
  // library and the good entries still load.
  std::vector<PluginProblem> problems;
  std::vector<std::filesystem::path> folders = detail::search_path(&problems);
  return load(std::move(folders), report, std::move(problems));
}

std::shared_ptr<Registry> make_registry(const std::vector<std::filesystem::path>& folders, PluginReport* report) {
  return load(folders, report, {});
}

std::int64_t split_rows(double fraction, std::int64_t samples, const std::string& source) {
  if (!(fraction > 0.0 && fraction < 1.0))
    throw UsageError(fmt::format("--split must be a fraction in (0, 1), got {}", fraction));
  const auto rows = static_cast<std::int64_t>(std::floor(fraction * static_cast<double>(samples)));
  if (rows < 1 || rows >= samples)
    throw DataError(fmt::format("--split {} leaves no rows on one side of a {}-row record", fraction, samples), source);
  return rows;
}

}  // namespace bayesid
