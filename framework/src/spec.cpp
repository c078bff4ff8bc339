// The spec-language parser: a hand-written lexer and recursive-descent parser that
// records byte positions for every node (the grammar is in bayesid/spec.hpp).
#include "bayesid/spec.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

#include "bayesid/error.hpp"
#include "bayesid/schema.hpp"

namespace bayesid::ast {

namespace {

constexpr std::size_t max_spec_length = 64 * 1024;
constexpr int max_depth = 64;

enum class Tok { name, number, string, lparen, rparen, lbracket, rbracket, comma, equals, pipe, end };

struct Token {
  Tok kind = Tok::end;
  std::size_t position = 0;
  std::size_t length = 0;
  std::string text;  // name text, decoded string, or number text
};

std::string describe(const Token& t) {
  switch (t.kind) {
    case Tok::name: return fmt::format("'{}'", t.text);
    case Tok::number: return fmt::format("number {}", t.text);
    case Tok::string: return "a string";
    case Tok::lparen: return "'('";
    case Tok::rparen: return "')'";
    case Tok::lbracket: return "'['";
    case Tok::rbracket: return "']'";
    case Tok::comma: return "','";
    case Tok::equals: return "'='";
    case Tok::pipe: return "'|'";
    case Tok::end: return "the end of the spec";
  }
  return "?";
}

bool is_ident_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.';
}
bool is_digit(char c) { return c >= '0' && c <= '9'; }

class Lexer {
 public:
  explicit Lexer(std::string_view spec) : spec_(spec) {}

  [[noreturn]] void fail(const std::string& message, std::size_t position, std::size_t length = 1) const {
    throw SpecError(message, std::string(spec_), position, length);
  }

  Token next() {
    while (pos_ < spec_.size() && (spec_[pos_] == ' ' || spec_[pos_] == '\t' || spec_[pos_] == '\n' ||
                                   spec_[pos_] == '\r'))
      ++pos_;
    Token t;
    t.position = pos_;
    if (pos_ >= spec_.size()) {
      t.kind = Tok::end;
      return t;
    }
    const char c = spec_[pos_];
    auto single = [&](Tok k) {
      t.kind = k;
      t.length = 1;
      ++pos_;
      return t;
    };
    switch (c) {
      case '(': return single(Tok::lparen);
      case ')': return single(Tok::rparen);
      case '[': return single(Tok::lbracket);
      case ']': return single(Tok::rbracket);
      case ',': return single(Tok::comma);
      case '=': return single(Tok::equals);
      case '|': return single(Tok::pipe);
      case '\'':
      case '"': return string_token();
      default: break;
    }
    if (is_digit(c) || c == '+' || c == '-' || c == '.') return number_token();
    if (is_ident_char(c)) return name_token();
    const unsigned char uc = static_cast<unsigned char>(c);
    if (uc < 0x20 || uc >= 0x7f)
      fail(fmt::format("unexpected byte 0x{:02x} (specs are plain ASCII)", static_cast<unsigned>(uc)), pos_);
    fail(fmt::format("unexpected character '{}'", c), pos_);
  }

 private:
  Token name_token() {
    Token t;
    t.kind = Tok::name;
    t.position = pos_;
    while (pos_ < spec_.size() && is_ident_char(spec_[pos_])) ++pos_;
    t.length = pos_ - t.position;
    t.text = std::string(spec_.substr(t.position, t.length));
    if (!bayesid::valid_name(t.text))
      fail(fmt::format("invalid name '{}': names are letters, digits and '_', start with a letter, and may be "
                       "joined by '.'",
                       t.text),
           t.position, t.length);
    return t;
  }

  Token number_token() {
    Token t;
    t.kind = Tok::number;
    t.position = pos_;
    std::size_t p = pos_;
    if (spec_[p] == '+' || spec_[p] == '-') ++p;
    const std::size_t digits_start = p;
    while (p < spec_.size() && is_digit(spec_[p])) ++p;
    bool mantissa_digits = p > digits_start;
    if (p < spec_.size() && spec_[p] == '.') {
      ++p;
      const std::size_t frac_start = p;
      while (p < spec_.size() && is_digit(spec_[p])) ++p;
      mantissa_digits = mantissa_digits || p > frac_start;
    }
    if (!mantissa_digits) fail("expected a number", pos_, std::max<std::size_t>(1, p - pos_));
    if (p < spec_.size() && (spec_[p] == 'e' || spec_[p] == 'E')) {
      std::size_t q = p + 1;
      if (q < spec_.size() && (spec_[q] == '+' || spec_[q] == '-')) ++q;
      const std::size_t exp_start = q;
      while (q < spec_.size() && is_digit(spec_[q])) ++q;
      if (q == exp_start) fail("expected digits in the exponent", pos_, q - pos_);
      p = q;
    }
    if (p < spec_.size() && (is_ident_char(spec_[p]))) {
      std::size_t q = p;
      while (q < spec_.size() && is_ident_char(spec_[q])) ++q;
      fail(fmt::format("malformed number '{}'", spec_.substr(pos_, q - pos_)), pos_, q - pos_);
    }
    t.length = p - pos_;
    t.text = std::string(spec_.substr(pos_, t.length));
    pos_ = p;
    return t;
  }

  Token string_token() {
    Token t;
    t.kind = Tok::string;
    t.position = pos_;
    const char quote_char = spec_[pos_++];
    std::string out;
    while (true) {
      if (pos_ >= spec_.size()) fail("unterminated string", t.position, spec_.size() - t.position);
      const char c = spec_[pos_];
      if (c == quote_char) {
        ++pos_;
        break;
      }
      if (c == '\\') {
        if (pos_ + 1 >= spec_.size()) fail("unterminated string", t.position, spec_.size() - t.position);
        const char e = spec_[pos_ + 1];
        switch (e) {
          case '\\': out += '\\'; break;
          case '\'': out += '\''; break;
          case '"': out += '"'; break;
          case 'n': out += '\n'; break;
          case 't': out += '\t'; break;
          default: {
            const auto ue = static_cast<unsigned char>(e);
            // Never echo a control or non-ASCII byte into the message (it would break the caret block).
            if (ue < 0x20 || ue >= 0x7f)
              fail(fmt::format("unknown escape in string: a backslash followed by byte 0x{:02x} (escapes are "
                               "\\\\ \\' \\\" \\n \\t)",
                               static_cast<unsigned>(ue)),
                   pos_, 2);
            fail(fmt::format("unknown escape '\\{}' in string (escapes are \\\\ \\' \\\" \\n \\t)", e), pos_, 2);
          }
        }
        pos_ += 2;
        continue;
      }
      if (static_cast<unsigned char>(c) < 0x20) fail("control character in string", pos_);
      out += c;
      ++pos_;
    }
    t.length = pos_ - t.position;
    t.text = std::move(out);
    return t;
  }

  std::string_view spec_;
  std::size_t pos_ = 0;
};

class Parser {
 public:
  explicit Parser(std::string_view spec) : spec_(spec), lexer_(spec) {
    if (spec.size() > max_spec_length)
      throw SpecError(fmt::format("spec is too long ({} bytes; at most {})", spec.size(), max_spec_length),
                      std::string(spec.substr(0, 200)), 0, 1);
    advance();
  }

  Pipeline pipeline() {
    Pipeline p;
    if (tok_.kind == Tok::end) fail("empty spec: expected a component, e.g. 'fir(n=50) | ls'", tok_);
    while (true) {
      p.elements.push_back(call());
      if (tok_.kind == Tok::pipe) {
        advance();
        if (tok_.kind == Tok::end) fail("expected a component after '|'", tok_);
        continue;
      }
      if (tok_.kind == Tok::end) break;
      fail(fmt::format("expected '|' or the end of the spec, found {}", describe(tok_)), tok_);
    }
    return p;
  }

  Value single_value() {
    if (tok_.kind == Tok::end) fail("empty value", tok_);
    Value v = value();
    if (tok_.kind != Tok::end) fail(fmt::format("expected the end of the value, found {}", describe(tok_)), tok_);
    return v;
  }

  Call single() {
    if (tok_.kind == Tok::end) fail("empty spec: expected a component", tok_);
    Call c = call();
    if (tok_.kind == Tok::pipe) fail("expected a single component here, not a pipeline", tok_);
    if (tok_.kind != Tok::end) fail(fmt::format("expected the end of the spec, found {}", describe(tok_)), tok_);
    return c;
  }

 private:
  [[noreturn]] void fail(const std::string& message, const Token& at) const {
    throw SpecError(message, std::string(spec_), at.position, std::max<std::size_t>(at.length, 1));
  }

  void advance() { tok_ = lexer_.next(); }

  void enter(const Token& at) {
    if (++depth_ > max_depth) fail(fmt::format("spec nests deeper than {} levels", max_depth), at);
  }
  void leave() { --depth_; }

  Call call() {
    if (tok_.kind != Tok::name) fail(fmt::format("expected a component name, found {}", describe(tok_)), tok_);
    if (tok_.text == "true" || tok_.text == "false")
      fail(fmt::format("expected a component name, found the boolean {}", tok_.text), tok_);
    Token name = tok_;
    advance();
    return call_rest(name);
  }

  // The name of a call has been consumed; parse its optional argument list.
  Call call_rest(const Token& name) {
    Call c;
    c.name = name.text;
    c.position = name.position;
    c.length = name.length;
    if (tok_.kind != Tok::lparen) return c;
    enter(tok_);
    c.has_parens = true;
    advance();
    while (tok_.kind != Tok::rparen) {
      c.args.push_back(arg());
      if (tok_.kind == Tok::comma) {
        advance();
        continue;
      }
      if (tok_.kind != Tok::rparen)
        fail(fmt::format("expected ',' or ')' after an argument of '{}', found {}", c.name, describe(tok_)), tok_);
    }
    c.length = tok_.position + 1 - c.position;
    advance();
    leave();
    return c;
  }

  Arg arg() {
    Arg a;
    if (tok_.kind == Tok::name) {
      // NAME '=' value, or a value that is itself a call / keyword.
      Token name = tok_;
      advance();
      if (tok_.kind == Tok::equals) {
        a.name = name.text;
        a.name_position = name.position;
        advance();
        a.value = value();
        return a;
      }
      a.value = value_after_name(name);
      return a;
    }
    a.value = value();
    return a;
  }

  Value value() {
    switch (tok_.kind) {
      case Tok::number: {
        Value v = number(tok_);
        advance();
        return v;
      }
      case Tok::string: {
        Value v;
        v.data = tok_.text;
        v.position = tok_.position;
        v.length = tok_.length;
        advance();
        return v;
      }
      case Tok::lbracket: return list();
      case Tok::name: {
        Token name = tok_;
        advance();
        return value_after_name(name);
      }
      default: fail(fmt::format("expected a value, found {}", describe(tok_)), tok_);
    }
  }

  // `name` has been consumed; it is a boolean keyword or the start of a call.
  Value value_after_name(const Token& name) {
    Value v;
    v.position = name.position;
    if (name.text == "true" || name.text == "false") {
      if (tok_.kind == Tok::lparen) fail(fmt::format("'{}' is a boolean and takes no arguments", name.text), tok_);
      v.data = name.text == "true";
      v.length = name.length;
      return v;
    }
    auto c = std::make_shared<Call>(call_rest(name));
    v.length = c->length;
    v.data = std::move(c);
    return v;
  }

  Value list() {
    Value v;
    v.position = tok_.position;
    enter(tok_);
    advance();
    std::vector<Value> items;
    while (tok_.kind != Tok::rbracket) {
      items.push_back(value());
      if (tok_.kind == Tok::comma) {
        advance();
        continue;
      }
      if (tok_.kind != Tok::rbracket)
        fail(fmt::format("expected ',' or ']' in a list, found {}", describe(tok_)), tok_);
    }
    v.length = tok_.position + 1 - v.position;
    advance();
    leave();
    v.data = std::move(items);
    return v;
  }

  Value number(const Token& t) const {
    Number n;
    n.text = t.text;
    const bool integral = t.text.find_first_of(".eE") == std::string::npos;
    const char* first = t.text.data();
    const char* last = t.text.data() + t.text.size();
    if (*first == '+') ++first;
    if (integral) {
      std::int64_t x = 0;
      auto [ptr, ec] = std::from_chars(first, last, x);
      if (ec == std::errc::result_out_of_range) fail(fmt::format("integer {} is out of range", t.text), t);
      if (ec != std::errc() || ptr != last) fail(fmt::format("malformed integer '{}'", t.text), t);
      n.integral = true;
      n.integer = x;
      n.real = static_cast<double>(x);
    } else {
      double x = 0;
      auto [ptr, ec] = std::from_chars(first, last, x);
      if (ec == std::errc::result_out_of_range) fail(fmt::format("number {} is out of range", t.text), t);
      if (ec != std::errc() || ptr != last) fail(fmt::format("malformed number '{}'", t.text), t);
      n.real = x;
    }
    Value v;
    v.data = std::move(n);
    v.position = t.position;
    v.length = t.length;
    return v;
  }

  std::string_view spec_;
  Lexer lexer_;
  Token tok_;
  int depth_ = 0;
};

}  // namespace

Pipeline parse_pipeline(std::string_view spec) { return Parser(spec).pipeline(); }
Call parse_call(std::string_view spec) { return Parser(spec).single(); }
Value parse_value(std::string_view spec) { return Parser(spec).single_value(); }

std::string quote(std::string_view text) {
  std::string out = "'";
  for (char c : text) {
    switch (c) {
      case '\\': out += "\\\\"; break;
      case '\'': out += "\\'"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default: out += c;
    }
  }
  return out + "'";
}

std::string format_real(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[64];
  auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, x);
  std::string s(buf, ptr);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

}  // namespace bayesid::ast
