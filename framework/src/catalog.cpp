// The component catalog: what `bayesid plugins` (and the Python package's plugins())
// lists, from the schemas.
#include <cmath>
#include <nlohmann/json.hpp>

#include "bayesid/registry.hpp"
#include "bayesid/spec.hpp"

namespace bayesid {

namespace {

nlohmann::json param_json(const ParamSpec& p) {
  nlohmann::json j = {{"name", p.name}, {"type", p.type_name()}, {"doc", p.doc}};
  j["default"] = p.default_text ? nlohmann::json(*p.default_text) : nlohmann::json(nullptr);
  j["range"] = p.range.unbounded() ? nlohmann::json(nullptr) : nlohmann::json(p.range.str());
  j["required"] = p.required();
  if (p.type == Type::enumeration) j["choices"] = p.choices;
  return j;
}

}  // namespace

std::vector<Hyper> default_hyperparameters(Registry& registry, const Registry::Entry& entry) {
  try {
    auto config = registry.bind_text(entry.schema.name, Kind::kernel);
    return registry.create<Kernel>(*config)->hyperparameters();
  } catch (const std::exception&) {
    return {};  // needs parameters to be built: nothing to show without them
  }
}

std::string range_text(double lo, double hi) {
  Range r;
  if (std::isfinite(lo)) r.lo = lo;
  if (std::isfinite(hi)) r.hi = hi;
  r.lo_open = !std::isfinite(lo);
  r.hi_open = !std::isfinite(hi);
  return r.unbounded() ? "(-inf, inf)" : r.str();
}

nlohmann::json components_json(Registry& registry, const std::vector<const Registry::Entry*>& entries) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto* e : entries) {
    nlohmann::json j = {{"kind", to_string(e->schema.kind)},
                        {"name", e->schema.name},
                        {"summary", e->schema.summary},
                        {"doc", e->schema.doc},
                        {"file", e->file}};
    j["params"] = nlohmann::json::array();
    for (const auto& p : e->schema.params) j["params"].push_back(param_json(p));
    if (e->schema.open_reals) j["open_reals"] = true;
    if (!e->schema.needs.empty()) j["needs"] = e->schema.needs;
    if (!e->schema.provides.empty()) j["provides"] = e->schema.provides;
    if (e->schema.kind == Kind::kernel) {
      j["hyperparameters"] = nlohmann::json::array();
      for (const auto& h : default_hyperparameters(registry, *e))
        j["hyperparameters"].push_back({{"name", h.name},
                                        {"range", range_text(h.lower, h.upper)},
                                        {"initial", h.initial},
                                        {"log", h.log},
                                        {"magnitude", h.magnitude},
                                        {"doc", h.doc}});
    }
    out.push_back(std::move(j));
  }
  return out;
}

}  // namespace bayesid
