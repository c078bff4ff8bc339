#include "bayesid/config.hpp"

#include <fmt/format.h>

#include <stdexcept>

#include "bayesid/error.hpp"
#include "bayesid/spec.hpp"

namespace bayesid {

namespace {
[[noreturn]] void wrong_type(const char* wanted) {
  throw std::logic_error(fmt::format("bayesid::Value: value is not {}", wanted));
}
}  // namespace

std::int64_t Value::as_int() const {
  if (const auto* v = std::get_if<std::int64_t>(&data)) return *v;
  wrong_type("an integer");
}

double Value::as_real() const {
  if (const auto* v = std::get_if<double>(&data)) return *v;
  if (const auto* v = std::get_if<std::int64_t>(&data)) return static_cast<double>(*v);
  wrong_type("a number");
}

bool Value::as_bool() const {
  if (const auto* v = std::get_if<bool>(&data)) return *v;
  wrong_type("a boolean");
}

const std::string& Value::as_string() const {
  if (const auto* v = std::get_if<std::string>(&data)) return *v;
  if (const auto* v = std::get_if<Symbol>(&data)) return v->name;
  wrong_type("a string");
}

const Value::List& Value::as_list() const {
  if (const auto* v = std::get_if<List>(&data)) return *v;
  wrong_type("a list");
}

const Config& Value::as_component() const {
  if (const auto* v = std::get_if<Component>(&data); v && *v) return **v;
  wrong_type("a component");
}

std::string Value::canonical() const {
  struct Printer {
    std::string operator()(std::monostate) const { return ""; }
    std::string operator()(std::int64_t v) const { return fmt::format("{}", v); }
    std::string operator()(double v) const { return ast::format_real(v); }
    std::string operator()(bool v) const { return v ? "true" : "false"; }
    std::string operator()(const std::string& v) const { return ast::quote(v); }
    std::string operator()(const Symbol& v) const { return v.name; }
    std::string operator()(const List& v) const {
      std::string s = "[";
      for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i].canonical();
      return s + "]";
    }
    std::string operator()(const Component& v) const { return v ? v->canonical() : ""; }
  };
  return std::visit(Printer{}, data);
}

bool operator==(const Value& a, const Value& b) {
  if (a.data.index() != b.data.index()) return false;
  if (const auto* ca = std::get_if<Value::Component>(&a.data)) {
    const auto& cb = std::get<Value::Component>(b.data);
    if (!*ca || !cb) return !*ca && !cb;
    return **ca == *cb;
  }
  return a.data == b.data;
}

bool Config::has(std::string_view param) const noexcept {
  for (const auto& [name, value] : params)
    if (name == param) return true;
  return false;
}

const Value& Config::at(std::string_view param) const {
  for (const auto& [name, value] : params)
    if (name == param) return value;
  throw std::logic_error(fmt::format("component '{}' has no parameter '{}' (or it was not given)",
                                     schema ? schema->name : "?", param));
}

void Config::fail(std::string_view param, const std::string& message) const {
  if (!param.empty())
    for (const auto* group : {&params, &extras})
      for (const auto& [name, value] : *group)
        if (name == param) fail_at(value.where, message);
  fail_at(where, message);
}

void Config::fail_at(const SourceRange& at, const std::string& message) const {
  // A default value has no place in the user's spec: point at the component instead.
  const SourceRange& place = at.from_default || !at.spec ? where : at;
  const std::string spec = place.spec ? *place.spec : canonical();
  throw SpecError(message, spec, place.spec ? place.position : 0, place.spec ? place.length : spec.size());
}

std::string Config::canonical() const {
  if (params.empty() && extras.empty()) return name();
  std::string s = name() + "(";
  bool first = true;
  for (const auto* group : {&params, &extras}) {
    for (const auto& [pname, value] : *group) {
      s += fmt::format("{}{}={}", first ? "" : ", ", pname, value.canonical());
      first = false;
    }
  }
  return s + ")";
}

bool operator==(const Config& a, const Config& b) {
  if (!a.schema || !b.schema) return a.schema == b.schema;
  return a.schema->kind == b.schema->kind && a.schema->name == b.schema->name && a.params == b.params &&
         a.extras == b.extras;
}

}  // namespace bayesid
