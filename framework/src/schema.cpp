#include "bayesid/schema.hpp"

#include <fmt/format.h>

#include <cmath>

#include <set>

#include "bayesid/core.hpp"
#include "bayesid/error.hpp"
#include "bayesid/spec.hpp"

namespace bayesid {

std::string_view to_string(Kind kind) noexcept {
  switch (kind) {
    case Kind::kernel: return "kernel";
    case Kind::model: return "model";
    case Kind::optimizer: return "optimizer";
    case Kind::sampler: return "sampler";
    case Kind::stage: return "stage";
    case Kind::dataset: return "dataset";
    case Kind::metric: return "metric";
  }
  return "?";
}

std::optional<Kind> kind_from_string(std::string_view text) noexcept {
  for (Kind k : all_kinds)
    if (to_string(k) == text) return k;
  return std::nullopt;
}

std::string_view to_string(Type type) noexcept {
  switch (type) {
    case Type::integer: return "int";
    case Type::real: return "real";
    case Type::boolean: return "bool";
    case Type::string: return "string";
    case Type::enumeration: return "enum";
    case Type::list: return "list";
    case Type::component: return "component";
  }
  return "?";
}

bool Range::contains(double x) const noexcept {
  if (std::isnan(x)) return false;
  if (lo && (lo_open ? !(x > *lo) : !(x >= *lo))) return false;
  if (hi && (hi_open ? !(x < *hi) : !(x <= *hi))) return false;
  return true;
}

namespace {
std::string bound_text(double v) {
  if (v == std::floor(v) && std::fabs(v) < 1e15) return fmt::format("{}", static_cast<long long>(v));
  return ast::format_real(v);
}
}  // namespace

std::string Range::str() const {
  if (unbounded()) return {};
  return fmt::format("{}{}, {}{}", lo && !lo_open ? "[" : "(", lo ? bound_text(*lo) : "-inf",
                     hi ? bound_text(*hi) : "inf", hi && !hi_open ? "]" : ")");
}

ParamSpec& ParamSpec::def(std::int64_t v) {
  default_text = fmt::format("{}", v);
  return *this;
}
ParamSpec& ParamSpec::def(double v) {
  default_text = ast::format_real(v);
  return *this;
}
ParamSpec& ParamSpec::def(bool v) {
  default_text = v ? "true" : "false";
  return *this;
}
ParamSpec& ParamSpec::def_spec(std::string text) {
  default_text = std::move(text);
  return *this;
}
ParamSpec& ParamSpec::in(Range r) {
  range = r;
  return *this;
}
ParamSpec& ParamSpec::min(double lo) {
  range.lo = lo;
  range.lo_open = false;
  if (!range.hi) range.hi_open = true;
  return *this;
}
ParamSpec& ParamSpec::max(double hi) {
  range.hi = hi;
  range.hi_open = false;
  if (!range.lo) range.lo_open = true;
  return *this;
}
ParamSpec& ParamSpec::opt() {
  optional = true;
  return *this;
}

std::string ParamSpec::type_name() const {
  switch (type) {
    case Type::enumeration: {
      std::string s = "enum{";
      for (std::size_t i = 0; i < choices.size(); ++i) s += (i ? "," : "") + choices[i];
      return s + "}";
    }
    case Type::component: return std::string(to_string(component_kind));
    case Type::list:
      return fmt::format("list<{}>", element == Type::component ? to_string(component_kind) : to_string(element));
    default: return std::string(to_string(type));
  }
}

namespace param {
namespace {
ParamSpec make(std::string name, Type type, std::string doc) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = type;
  p.doc = std::move(doc);
  return p;
}
}  // namespace
ParamSpec integer(std::string name, std::string doc) { return make(std::move(name), Type::integer, std::move(doc)); }
ParamSpec real(std::string name, std::string doc) { return make(std::move(name), Type::real, std::move(doc)); }
ParamSpec boolean(std::string name, std::string doc) { return make(std::move(name), Type::boolean, std::move(doc)); }
ParamSpec string(std::string name, std::string doc) { return make(std::move(name), Type::string, std::move(doc)); }
ParamSpec enumeration(std::string name, std::vector<std::string> choices, std::string doc) {
  ParamSpec p = make(std::move(name), Type::enumeration, std::move(doc));
  p.choices = std::move(choices);
  return p;
}
ParamSpec component(std::string name, Kind kind, std::string doc) {
  ParamSpec p = make(std::move(name), Type::component, std::move(doc));
  p.component_kind = kind;
  return p;
}
ParamSpec list(std::string name, Type element, std::string doc) {
  ParamSpec p = make(std::move(name), Type::list, std::move(doc));
  p.element = element;
  return p;
}
ParamSpec component_list(std::string name, Kind kind, std::string doc) {
  ParamSpec p = make(std::move(name), Type::list, std::move(doc));
  p.element = Type::component;
  p.component_kind = kind;
  return p;
}
}  // namespace param

Schema& Schema::add(ParamSpec p) {
  params.push_back(std::move(p));
  return *this;
}
Schema& Schema::describe(std::string text) {
  doc = std::move(text);
  return *this;
}
Schema& Schema::need(std::string capability) {
  needs.push_back(std::move(capability));
  return *this;
}
Schema& Schema::provide(std::string capability) {
  provides.push_back(std::move(capability));
  return *this;
}
Schema& Schema::accept_open_reals() {
  open_reals = true;
  return *this;
}

const ParamSpec* Schema::find(std::string_view param_name) const noexcept {
  for (const auto& p : params)
    if (p.name == param_name) return &p;
  return nullptr;
}

bool valid_name(std::string_view name) noexcept {
  bool at_start = true;
  for (char c : name) {
    const bool letter = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z');
    if (at_start) {
      if (!letter) return false;
      at_start = false;
    } else if (c == '.') {
      at_start = true;
    } else if (!(letter || (c >= '0' && c <= '9') || c == '_')) {
      return false;
    }
  }
  return !at_start;
}

// Hyperparameter names: lower case, because they are spec NAMEs (`fixed(lambda=2)`),
// result keys and the parameters of a kernel's grid; no '.', because the framework
// qualifies them with prefixes ("k1." in a sum, "y."/"u." in ARX) and a dotted
// leaf name would clash with those; unique, because the result is keyed by name.
bool valid_hyper_name(std::string_view name, bool prefixed) noexcept {
  bool at_start = true;
  for (char c : name) {
    if (at_start) {
      if (!(c >= 'a' && c <= 'z')) return false;
      at_start = false;
    } else if (c == '.') {
      if (!prefixed) return false;
      at_start = true;
    } else if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_')) {
      return false;
    }
  }
  return !at_start;
}

void check_hyperparameter_names(const std::vector<Hyper>& hypers, std::string_view who, bool prefixed) {
  static constexpr const char* rule =
      "hyperparameter names match [a-z][a-z0-9_]*, are unique within a kernel and contain no '.' (the framework "
      "adds the prefixes k1., y., ...)";
  std::set<std::string_view> seen;
  for (const auto& h : hypers) {
    if (!valid_hyper_name(h.name, prefixed))
      throw PluginError(fmt::format("{}: invalid hyperparameter name '{}': {}", who, h.name, rule));
    if (!seen.insert(h.name).second)
      throw PluginError(fmt::format("{}: hyperparameter '{}' is declared twice: {}", who, h.name, rule));
  }
}

}  // namespace bayesid
