// bayesid — component schemas (DESIGN.md §4).
//
// A schema declares a component: its kind, name, one-line summary and, for every
// parameter, its type, default, range and a doc line. One schema drives the spec
// binder, the `bayesid plugins` listing, `explain` and canonical printing.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace bayesid {

/// The component kinds the registry knows.
enum class Kind { kernel, model, optimizer, sampler, stage, dataset, metric };

inline constexpr Kind all_kinds[] = {Kind::kernel, Kind::model,  Kind::optimizer, Kind::sampler,
                                     Kind::stage,  Kind::dataset, Kind::metric};

[[nodiscard]] std::string_view to_string(Kind kind) noexcept;
[[nodiscard]] std::optional<Kind> kind_from_string(std::string_view text) noexcept;

/// The type of a parameter value.
enum class Type { integer, real, boolean, string, enumeration, list, component };

[[nodiscard]] std::string_view to_string(Type type) noexcept;

/// A closed, open or half-open interval for integer and real parameters (and for
/// the length of lists). An absent bound is infinite.
struct Range {
  std::optional<double> lo;
  std::optional<double> hi;
  bool lo_open = false;
  bool hi_open = false;

  [[nodiscard]] bool contains(double x) const noexcept;
  [[nodiscard]] bool unbounded() const noexcept { return !lo && !hi; }
  /// "[0, 1]", "(0, 1]", "[1, inf)", "" when unbounded.
  [[nodiscard]] std::string str() const;

  static Range closed(double lo, double hi) { return {lo, hi, false, false}; }
  static Range at_least(double lo) { return {lo, std::nullopt, false, true}; }
  static Range above(double lo) { return {lo, std::nullopt, true, true}; }
  static Range at_most(double hi) { return {std::nullopt, hi, true, false}; }
};

/// How a parameter is specified. Build one with the helpers in namespace `param`.
struct ParamSpec {
  std::string name;
  Type type = Type::real;
  std::string doc;
  /// Default as spec text ("50", "tc", "'abc'", "[1, 2]"); parsed and bound like user text.
  std::optional<std::string> default_text;
  /// A parameter without a default is required unless `optional` is set.
  bool optional = false;
  Range range;                       ///< integer/real value range; list length range
  std::vector<std::string> choices;  ///< enumeration values (identifiers)
  Kind component_kind = Kind::kernel;  ///< for Type::component, and lists of components
  Type element = Type::real;         ///< for Type::list: the element type

  // Fluent setters, so schemas read like declarations.
  ParamSpec& def(std::int64_t v);
  ParamSpec& def(int v) { return def(static_cast<std::int64_t>(v)); }
  ParamSpec& def(double v);
  ParamSpec& def(bool v);
  /// Default given as spec text, exactly as a user would write it.
  ParamSpec& def_spec(std::string text);
  ParamSpec& in(Range r);
  ParamSpec& min(double lo);
  ParamSpec& max(double hi);
  ParamSpec& opt();

  [[nodiscard]] bool required() const noexcept { return !default_text && !optional; }
  /// "int", "real", "enum{zero,drop}", "kernel", "list<real>", "list<kernel>".
  [[nodiscard]] std::string type_name() const;
};

namespace param {
ParamSpec integer(std::string name, std::string doc);
ParamSpec real(std::string name, std::string doc);
ParamSpec boolean(std::string name, std::string doc);
ParamSpec string(std::string name, std::string doc);
ParamSpec enumeration(std::string name, std::vector<std::string> choices, std::string doc);
ParamSpec component(std::string name, Kind kind, std::string doc);
ParamSpec list(std::string name, Type element, std::string doc);
ParamSpec component_list(std::string name, Kind kind, std::string doc);
}  // namespace param

/// A component's declaration.
struct Schema {
  Kind kind = Kind::stage;
  std::string name;
  std::string summary;  ///< one line
  std::string doc;      ///< optional longer text (paragraphs), shown by `bayesid plugins NAME`
  std::vector<ParamSpec> params;
  /// Accept named real arguments that are not in `params` (e.g. `fixed(lambda=2)`,
  /// whose names depend on the model); the component validates them itself.
  bool open_reals = false;
  /// Pipeline capabilities this element needs before it ("model", "hyperparameters", ...)
  /// and those it provides; the pipeline builder checks the chain before any data is read.
  std::vector<std::string> needs;
  std::vector<std::string> provides;

  Schema() = default;
  Schema(Kind k, std::string n, std::string s) : kind(k), name(std::move(n)), summary(std::move(s)) {}

  Schema& add(ParamSpec p);
  Schema& describe(std::string text);
  Schema& need(std::string capability);
  Schema& provide(std::string capability);
  Schema& accept_open_reals();

  [[nodiscard]] const ParamSpec* find(std::string_view param_name) const noexcept;
};

/// Whether `name` is a valid component/parameter NAME of the spec language:
/// [A-Za-z][A-Za-z0-9_]* ('.' [A-Za-z][A-Za-z0-9_]*)*. Names are case-sensitive;
/// components are lower case by convention, parameters follow the thesis (N, n).
[[nodiscard]] bool valid_name(std::string_view name) noexcept;

}  // namespace bayesid
