// bayesid plugins: list the registered components from their schemas.
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "cli.hpp"

namespace bayesid::cli {

namespace fs = std::filesystem;

namespace {

// --- plugins ------------------------------------------------------------------

int plugins_main(const po::variables_map& vm) {
  Registry& registry = Registry::instance();
  std::optional<Kind> kind;
  if (vm.count("kind")) {
    const std::string k = vm["kind"].as<std::string>();
    kind = kind_from_string(k);
    if (!kind) throw UsageError(fmt::format("unknown kind '{}' (kinds: kernel, model, optimizer, sampler, stage, dataset, metric)", k));
  }
  std::vector<const Registry::Entry*> entries = registry.entries(kind);
  if (vm.count("name")) {
    const std::string name = vm["name"].as<std::string>();
    std::vector<const Registry::Entry*> chosen;
    for (const auto* e : entries)
      if (e->schema.name == name) chosen.push_back(e);
    if (chosen.empty()) {
      std::vector<Kind> kinds(std::begin(all_kinds), std::end(all_kinds));
      auto s = registry.suggest(name, kinds);
      throw UsageError(fmt::format("no component named '{}'{}", name,
                                   s.empty() ? "" : fmt::format(" (did you mean '{}'?)", s.front())));
    }
    entries = chosen;
  }
  if (vm.count("json")) {
    const nlohmann::json out = components_json(registry, entries);
    std::cout << out.dump(2) << "\n";
    return 0;
  }
  std::optional<Kind> last;
  for (const auto* e : entries) {
    const Schema& s = e->schema;
    if (!last || *last != s.kind) {
      std::cout << (last ? "\n" : "") << fmt::format("== {}s ==\n", to_string(s.kind));
      last = s.kind;
    }
    std::cout << fmt::format("\n{} — {}\n", s.name, s.summary);
    std::cout << fmt::format("  from {}\n", fs::path(e->file).filename().string());
    if (vm.count("name") && !s.doc.empty()) std::cout << "  " << s.doc << "\n";
    if (s.params.empty()) std::cout << "  (no parameters)\n";
    for (const auto& p : s.params) {
      std::string extra;
      if (p.default_text) extra += fmt::format("  default {}", *p.default_text);
      else if (p.required()) extra += "  required";
      else extra += "  optional";
      if (!p.range.unbounded()) extra += fmt::format("  range {}", p.range.str());
      std::cout << fmt::format("  {:<10} {:<16}{}\n  {:<10} {}\n", p.name, p.type_name(), extra, "", p.doc);
    }
    if (s.open_reals) std::cout << "  (also takes named reals, e.g. hyperparameter values)\n";
    if (!s.needs.empty()) {
      std::string needs;
      for (const auto& n : s.needs) needs += (needs.empty() ? "" : ", ") + n;
      std::cout << "  needs before it: " << needs << "\n";
    }
    if (s.kind == Kind::kernel) {
      for (const auto& h : default_hyperparameters(registry, *e))
        std::cout << fmt::format("  hyperparameter {:<8} {:<12} initial {}  {}\n", h.name, range_text(h.lower, h.upper),
                                 h.initial, h.doc);
    }
  }
  if (entries.empty()) std::cout << "no components registered\n";
  if (vm.count("verbose")) {
    // What was searched and what was found there (the plugins, then the files skipped).
    std::cout << "\n== search path ==\n";
    for (const auto& folder : Registry::default_search_path()) std::cout << "  " << folder.string() << "\n";
    const auto cache = Registry::default_cache_file();
    std::cout << "registry cache: " << (cache ? cache->string() : std::string("off (every plugin is loaded)")) << "\n";
    std::cout << "\n== plugin files ==\n";
    for (const auto& p : registry.plugins())
      std::cout << fmt::format("  {}  {} {} ({} component{})\n", p.file, p.name, p.version, p.components.size(),
                               p.components.size() == 1 ? "" : "s");
    std::cout << "\n== skipped files (not plugins) ==\n";
    if (registry.skipped().empty()) std::cout << "  (none)\n";
    for (const auto& f : registry.skipped()) std::cout << fmt::format("  {}: {}\n", f.file, f.reason);
  }
  return 0;
}

}  // namespace

Command plugins_command() {
  return {"plugins", "plugins [NAME] [--kind K] [--json] [--verbose]", "list every registered component with its parameters",
         [] {
           po::options_description d("plugins options");
           d.add_options()("kind,k", po::value<std::string>(), "only this kind (kernel, model, optimizer, sampler, stage, dataset, metric)")(
               "json", "print a JSON array of {kind, name, summary, params: [{name, type, default, range, doc}]}")(
               "name", po::value<std::string>(), "only this component (also shows its long description)")(
               "verbose,v", "also list the search path, the plugin files and the .so files skipped as not plugins");
           return d;
         },
         [] { return one_positional("name"); },
         plugins_main};
}

}  // namespace bayesid::cli
