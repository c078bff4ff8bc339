// bayesid — bound component configurations.
//
// The binder turns a parsed spec call into a Config: the component's schema, every
// parameter with its typed value (defaults filled in) and where in the spec each
// came from, so that a component can still point a caret at a bad value after
// binding (Config::fail). Configs are immutable once bound.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "bayesid/schema.hpp"

namespace bayesid {

class Registry;
struct Config;

/// Where a value came from: the spec text and a byte range in it. A default value
/// points at its schema's default text instead (`from_default`).
struct SourceRange {
  std::shared_ptr<const std::string> spec;
  std::size_t position = 0;
  std::size_t length = 0;
  bool from_default = false;
};

/// An enumeration value (an identifier, printed without quotes).
struct Symbol {
  std::string name;
  friend bool operator==(const Symbol&, const Symbol&) = default;
};

/// A bound parameter value.
struct Value {
  using List = std::vector<Value>;
  using Component = std::shared_ptr<const Config>;
  std::variant<std::monostate, std::int64_t, double, bool, std::string, Symbol, List, Component> data;
  SourceRange where;

  [[nodiscard]] bool empty() const noexcept { return std::holds_alternative<std::monostate>(data); }
  [[nodiscard]] std::int64_t as_int() const;
  /// Reals and integers both read as double.
  [[nodiscard]] double as_real() const;
  [[nodiscard]] bool as_bool() const;
  /// Strings and enumeration values.
  [[nodiscard]] const std::string& as_string() const;
  [[nodiscard]] const List& as_list() const;
  [[nodiscard]] const Config& as_component() const;
  /// Canonical spec text of the value.
  [[nodiscard]] std::string canonical() const;

  friend bool operator==(const Value& a, const Value& b);
};

/// A component bound against its schema: what a factory receives.
struct Config {
  const Schema* schema = nullptr;  ///< owned by the registry that bound it
  Registry* registry = nullptr;    ///< the registry that bound it (creates nested components)
  SourceRange where;               ///< the component's name in the spec
  /// Every schema parameter in schema order, defaults filled in; an optional
  /// parameter that was not given is absent.
  std::vector<std::pair<std::string, Value>> params;
  /// Extra named reals (only for schemas with open_reals), in spec order.
  std::vector<std::pair<std::string, Value>> extras;

  [[nodiscard]] Kind kind() const noexcept { return schema->kind; }
  [[nodiscard]] const std::string& name() const noexcept { return schema->name; }

  [[nodiscard]] bool has(std::string_view param) const noexcept;
  /// The value of a schema parameter; throws std::logic_error for an undeclared name.
  [[nodiscard]] const Value& at(std::string_view param) const;
  [[nodiscard]] std::int64_t integer(std::string_view param) const { return at(param).as_int(); }
  [[nodiscard]] double real(std::string_view param) const { return at(param).as_real(); }
  [[nodiscard]] bool boolean(std::string_view param) const { return at(param).as_bool(); }
  [[nodiscard]] const std::string& string(std::string_view param) const { return at(param).as_string(); }
  [[nodiscard]] const Config& component(std::string_view param) const { return at(param).as_component(); }
  [[nodiscard]] const Value::List& list(std::string_view param) const { return at(param).as_list(); }

  /// Create the nested component held by parameter `param` (see Registry::create).
  template <class T>
  [[nodiscard]] std::shared_ptr<T> make(std::string_view param) const;

  /// Throw a SpecError with a caret under the value of `param` (or the component
  /// name when `param` is empty). For errors a factory finds after binding.
  [[noreturn]] void fail(std::string_view param, const std::string& message) const;
  /// Same, for a value of this config (a list element, an extra).
  [[noreturn]] void fail_at(const SourceRange& where, const std::string& message) const;

  /// Canonical spec text: `name` or `name(a=1, b=tc(...))`, every parameter named.
  [[nodiscard]] std::string canonical() const;

  friend bool operator==(const Config& a, const Config& b);
};

}  // namespace bayesid
