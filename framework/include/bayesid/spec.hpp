// bayesid — the spec language (docs/spec-language.md):
//
//     pipeline := element ('|' element)*
//     element  := call
//     call     := NAME [ '(' [ arg (',' arg)* [','] ] ')' ]
//     arg      := [ NAME '=' ] value
//     value    := NUMBER | STRING | true | false | '[' [ value (',' value)* [','] ] ']' | call
//     NAME     := [A-Za-z][A-Za-z0-9_]* ( '.' [A-Za-z][A-Za-z0-9_]* )*   (case-sensitive)
//     NUMBER   := [+-]? digits [ '.' digits ] [ (e|E) [+-]? digits ] | [+-]? '.' digits ... | inf | nan (rejected)
//     STRING   := '...' | "..."   (backslash escapes \\ \' \" \n \t)
//
// The parser only checks syntax; names, types and ranges are checked by the binder
// (Registry::bind) against component schemas. Every node records its byte range.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace bayesid::ast {

struct Call;

struct Number {
  std::string text;  ///< as written
  bool integral = false;
  std::int64_t integer = 0;  ///< when integral
  double real = 0.0;
};

struct Value {
  std::variant<Number, std::string, bool, std::vector<Value>, std::shared_ptr<Call>> data;
  std::size_t position = 0;
  std::size_t length = 0;
};

struct Arg {
  std::optional<std::string> name;
  std::size_t name_position = 0;
  Value value;
};

struct Call {
  std::string name;
  std::size_t position = 0;  ///< of the name
  std::size_t length = 0;    ///< of the whole call, name to closing parenthesis
  bool has_parens = false;
  std::vector<Arg> args;
};

struct Pipeline {
  std::vector<Call> elements;
};

/// Parse a pipeline. Throws SpecError (with position) on a syntax error; also
/// rejects specs longer than 64 KiB and nesting deeper than 64 levels.
[[nodiscard]] Pipeline parse_pipeline(std::string_view spec);
/// Parse exactly one call ("tc", "bank(N=500)").
[[nodiscard]] Call parse_call(std::string_view spec);
/// Parse exactly one value ("50", "[1, 2]", "tc(beta=0.9)") — schema defaults.
[[nodiscard]] Value parse_value(std::string_view spec);

/// Quote a string for the spec language: 'text' with \\ and \' escaped.
[[nodiscard]] std::string quote(std::string_view text);
/// Shortest decimal text that reads back to exactly `x` (always with '.' or 'e').
[[nodiscard]] std::string format_real(double x);

}  // namespace bayesid::ast
