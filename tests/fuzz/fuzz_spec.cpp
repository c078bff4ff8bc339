// libFuzzer harness for the spec parser (framework/src/spec.cpp).
//
// Any input either parses or throws a SpecError; anything else (another exception,
// a crash, a sanitizer report) is a bug. Also checked: a SpecError's position lies
// in the spec and its report() is the three-line caret block with the caret under
// it; every parsed node lies inside the input; numbers and strings print back
// (format_real, quote) to text that parses to the same value.
#include <bayesid/error.hpp>
#include <bayesid/spec.hpp>

#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

namespace {

namespace ast = bayesid::ast;

[[noreturn]] void bug(const char* what) {
  std::fprintf(stderr, "fuzz_spec: invariant broken: %s\n", what);
  std::abort();
}

void check_error(const bayesid::SpecError& e, std::string_view input) {
  if (e.position() > input.size()) bug("error position past the end of the spec");
  if (e.position() > e.spec().size()) bug("error position past the end of its spec");
  if (e.length() == 0) bug("empty error range");
  const std::string report = e.report();
  // "spec error: MESSAGE\n  SPEC\n  <spaces>^^^"
  const std::size_t first = report.find('\n');
  const std::size_t second = first == std::string::npos ? first : report.find('\n', first + 1);
  if (second == std::string::npos || report.find('\n', second + 1) != std::string::npos)
    bug("the report is not three lines (a message with a raw newline?)");
  if (report.compare(0, first, "spec error: " + e.message()) != 0) bug("first report line is not the message");
  const std::string carets = report.substr(second + 1);
  const std::size_t at = carets.find('^');
  if (carets.compare(0, 2, "  ") != 0 || at == std::string::npos) bug("no caret line");
  if (carets.find_first_not_of(' ') != at || carets.find_first_not_of('^', at) != std::string::npos)
    bug("the caret line is not spaces then carets");
  // The caret column counts UTF-8 characters before the position.
  std::size_t column = 0;
  for (std::size_t i = 0; i < e.position() && i < e.spec().size(); ++i)
    if ((static_cast<unsigned char>(e.spec()[i]) & 0xC0) != 0x80) ++column;
  if (at != 2 + column) bug("the caret is not under the error position");
}

void check_value(const ast::Value& v, std::size_t size);

void check_call(const ast::Call& c, std::size_t size) {
  if (c.position + c.length > size || c.length < c.name.size()) bug("call range outside the input");
  for (const auto& a : c.args) {
    if (a.name && a.name_position + a.name->size() > size) bug("argument name outside the input");
    check_value(a.value, size);
  }
}

void check_value(const ast::Value& v, std::size_t size) {
  if (v.position + v.length > size || v.length == 0) bug("value range outside the input");
  if (const auto* n = std::get_if<ast::Number>(&v.data)) {
    if (!n->integral) {
      const std::string text = ast::format_real(n->real);
      const ast::Value back = ast::parse_value(text);
      const auto* m = std::get_if<ast::Number>(&back.data);
      if (!m || m->integral || std::bit_cast<std::uint64_t>(m->real) != std::bit_cast<std::uint64_t>(n->real))
        bug("format_real does not read back");
    } else if (static_cast<double>(n->integer) != n->real) {
      bug("integer and real of a number differ");
    }
  } else if (const auto* s = std::get_if<std::string>(&v.data)) {
    const ast::Value back = ast::parse_value(ast::quote(*s));
    const auto* t = std::get_if<std::string>(&back.data);
    if (!t || *t != *s) bug("quote does not read back");
  } else if (const auto* items = std::get_if<std::vector<ast::Value>>(&v.data)) {
    for (const auto& item : *items) check_value(item, size);
  } else if (const auto* c = std::get_if<std::shared_ptr<ast::Call>>(&v.data)) {
    if (!*c) bug("null call");
    check_call(**c, size);
  }
}

template <class F>
void attempt(std::string_view input, F&& f) {
  try {
    f();
  } catch (const bayesid::SpecError& e) {
    check_error(e, input);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  attempt(input, [&] {
    const ast::Pipeline p = ast::parse_pipeline(input);
    if (p.elements.empty()) bug("empty pipeline parsed");
    for (const auto& c : p.elements) check_call(c, size);
  });
  attempt(input, [&] { check_value(ast::parse_value(input), size); });
  attempt(input, [&] { check_call(ast::parse_call(input), size); });
  return 0;
}
