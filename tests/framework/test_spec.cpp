// The spec language: the parser (framework/src/spec.cpp), the binder (bind.cpp),
// canonical printing (config.cpp), Config::fail and the pipeline's needs check.
//
// Error tests write the spec with the offending text between « and », e.g.
// "fir(n=«1.5»)": the SpecError must point exactly there, and its report() must
// show the spec with carets exactly under it.
#include <bayesid/config.hpp>
#include <bayesid/error.hpp>
#include <bayesid/pipeline.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/spec.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "support.hpp"

namespace {

using namespace bayesid;
using std::string;

// ------------------------------------------------------------------ marked specs

struct Marked {
  string spec;
  std::size_t position = 0;
  std::size_t length = 0;
};

Marked mark(std::string_view text) {
  const std::string_view open = "«", close = "»";
  const std::size_t a = text.find(open);
  const std::size_t b = text.find(close);
  REQUIRE_MESSAGE(a != std::string_view::npos, "test bug: no « in ", text);
  REQUIRE_MESSAGE(b != std::string_view::npos, "test bug: no » in ", text);
  REQUIRE(a < b);
  Marked m;
  m.spec = string(text.substr(0, a)) + string(text.substr(a + open.size(), b - a - open.size())) +
           string(text.substr(b + close.size()));
  m.position = a;
  m.length = b - a - open.size();
  return m;
}

std::vector<string> lines_of(const string& text) {
  std::vector<string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t at = text.find('\n', start);
    out.push_back(text.substr(start, at == string::npos ? string::npos : at - start));
    if (at == string::npos) return out;
    start = at + 1;
  }
}

// The report of an error in an ASCII spec: three lines, the carets under the offending text.
void check_report(const SpecError& e) {
  string shown = e.spec();
  std::replace_if(shown.begin(), shown.end(), [](char c) { return c == '\n' || c == '\t' || c == '\r'; }, ' ');
  const auto lines = lines_of(e.report());
  REQUIRE(lines.size() == 3);
  CHECK(lines[0] == "spec error: " + e.message());
  CHECK(lines[1] == "  " + shown);
  const std::size_t width = std::max<std::size_t>(1, std::min(e.length(), shown.size() - e.position()));
  CHECK(lines[2] == "  " + string(e.position(), ' ') + string(width, '^'));
  // The carets stand exactly under the offending text.
  if (e.position() < shown.size()) CHECK(lines[1].substr(2 + e.position(), width) == shown.substr(e.position(), width));
}

using Action = std::function<void(const string&)>;

void expect_error(const Action& action, std::string_view marked, std::initializer_list<std::string_view> parts) {
  const Marked m = mark(marked);
  CAPTURE(m.spec);
  bool thrown = false;
  try {
    action(m.spec);
  } catch (const SpecError& e) {
    thrown = true;
    CAPTURE(e.report());
    CHECK(e.spec() == m.spec);
    CHECK(e.position() == m.position);
    CHECK(e.length() == std::max<std::size_t>(m.length, 1));
    for (const auto part : parts) CHECK_MESSAGE(e.message().find(part) != string::npos, "message lacks: ", part);
    CHECK(e.exit_code() == ExitCode::usage);
    check_report(e);
  }
  CHECK_MESSAGE(thrown, "no SpecError for ", m.spec);
}

const Action parse_pipeline = [](const string& s) { (void)ast::parse_pipeline(s); };
const Action parse_value = [](const string& s) { (void)ast::parse_value(s); };
const Action parse_call = [](const string& s) { (void)ast::parse_call(s); };

// ------------------------------------------------------------------ a test registry

class FakeKernel final : public Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override { return {}; }
  void matrix(Eigen::Index n, const Eigen::VectorXd&, Eigen::MatrixXd& K) const override {
    K = Eigen::MatrixXd::Identity(n, n);
  }
  void gradient(Eigen::Index, const Eigen::VectorXd&, std::vector<Eigen::MatrixXd>& dK) const override { dK.clear(); }
};

class FakeModel final : public Model {
 public:
  explicit FakeModel(std::shared_ptr<Kernel> kernel) : kernel_(std::move(kernel)) {}
  Eigen::Index dim(const Dataset&) const override { return 1; }
  Eigen::Index min_samples(const Dataset&) const override { return 1; }
  Regression regression(const Dataset&, Eigen::Index) const override { throw std::logic_error("unused"); }
  Prior prior(const Dataset&) const override { throw std::logic_error("unused"); }
  Eigen::VectorXd predict(const Eigen::VectorXd&, const Dataset&, Eigen::Index) const override {
    throw std::logic_error("unused");
  }
  Eigen::VectorXd simulate(const Eigen::VectorXd&, const Dataset&, Eigen::Index) const override {
    throw std::logic_error("unused");
  }
  Eigen::MatrixXd impulse_response(const Eigen::VectorXd&, const Dataset&, Eigen::Index) const override {
    throw std::logic_error("unused");
  }
  Eigen::Index impulse_length() const override { return 1; }

 private:
  std::shared_ptr<Kernel> kernel_;
};

class FakeStage final : public Stage {
 public:
  void run(Workspace&) const override {}
};

class FakeOptimizer final : public Optimizer {
 public:
  OptimizeResult minimize(const Objective&, const Eigen::VectorXd& x0) const override {
    OptimizeResult r;
    r.x = x0;
    return r;
  }
};

// Nested components are created too, so that a nested factory's Config::fail is reached.
void create_nested(const Config& c) {
  for (const auto& [name, value] : c.params) {
    if (std::holds_alternative<Value::Component>(value.data)) {
      const Config& inner = value.as_component();
      switch (inner.kind()) {
        case Kind::kernel: (void)c.registry->create<Kernel>(inner); break;
        case Kind::optimizer: (void)c.registry->create<Optimizer>(inner); break;
        default: break;
      }
    } else if (const auto* list = std::get_if<Value::List>(&value.data)) {
      for (const auto& item : *list)
        if (std::holds_alternative<Value::Component>(item.data)) (void)c.registry->create<Kernel>(item.as_component());
    }
  }
}

std::unique_ptr<Kernel> make_kernel(const Config& c) {
  create_nested(c);
  return std::make_unique<FakeKernel>();
}
std::unique_ptr<Stage> make_stage(const Config& c) {
  create_nested(c);
  return std::make_unique<FakeStage>();
}

Schema schema(Kind kind, string name) { return Schema(kind, std::move(name), "a test component"); }

// Components the random spec generator may use. The others fail on purpose.
const std::set<string> good_components = {"tc", "sk", "my.kern", "sum", "mdl", "mm", "ls", "st", "fx", "opt1", "opt2"};

std::unique_ptr<Registry> test_registry() {
  auto r = std::make_unique<Registry>();
  using namespace param;
  // ---- kernels
  r->add<Kernel>(schema(Kind::kernel, "tc"), make_kernel);
  r->add<Kernel>(schema(Kind::kernel, "sk")
                     .add(real("scale", "a scale in (0, inf)").def(1.0).in(Range::above(0)))
                     .add(boolean("flag", "a flag").def(false)),
                 make_kernel);
  r->add<Kernel>(schema(Kind::kernel, "my.kern")
                     .add(real("width", "in [0, 1]").def(0.5).in(Range::closed(0, 1)))
                     .add(enumeration("shape", {"flat", "peaked"}, "a shape").def_spec("flat")),
                 make_kernel);
  r->add<Kernel>(schema(Kind::kernel, "sum")
                     .add(component_list("parts", Kind::kernel, "1 to 3 kernels").in(Range::closed(1, 3)))
                     .add(list("weights", Type::real, "0 to 3 weights").in(Range::closed(0, 3)).opt()),
                 make_kernel);
  // ---- models
  r->add<Model>(schema(Kind::model, "mdl")
                    .add(integer("n", "an order in [1, 1000]").def(10).in(Range::closed(1, 1000)))
                    .add(component("kernel", Kind::kernel, "a kernel").def_spec("sk"))
                    .add(enumeration("mode", {"fast", "exact", "auto_tune"}, "a mode").def_spec("fast"))
                    .add(param::string("label", "a label").def_spec("'x'"))
                    .add(real("tol", "in (0, 1]").def(0.5).in(Range{0.0, 1.0, true, false}))
                    .add(list("gains", Type::real, "at most 3 reals").def_spec("[]").in(Range::closed(0, 3)))
                    .provide("model"),
                [](const Config& c) -> std::unique_ptr<Model> {
                  return std::make_unique<FakeModel>(c.make<Kernel>("kernel"));
                });
  r->add<Model>(schema(Kind::model, "mm")
                    .add(integer("order", "any integer (required)"))
                    .add(real("rate", "in [0, 1) (required)").in(Range{0.0, 1.0, false, true}))
                    .add(param::string("note", "an optional note").opt())
                    .provide("model"),
                [](const Config&) -> std::unique_ptr<Model> { return std::make_unique<FakeModel>(nullptr); });
  // ---- stages
  r->add<Stage>(schema(Kind::stage, "ls")
                    .add(real("tol", "in [0, 1)").def(0.0).in(Range{0.0, 1.0, false, true}))
                    .need("model")
                    .provide("estimate"),
                make_stage);
  r->add<Stage>(schema(Kind::stage, "st")
                    .add(integer("iters", "at least 0").def(100).min(0))
                    .add(enumeration("method", {"grad", "newton"}, "a method").def_spec("grad"))
                    .add(component_list("kernels", Kind::kernel, "any number of kernels").def_spec("[]"))
                    .add(component("optimizer", Kind::optimizer, "an optimizer").def_spec("opt1"))
                    .add(boolean("verbose", "optional").opt())
                    .need("model")
                    .provide("estimate"),
                make_stage);
  r->add<Stage>(schema(Kind::stage, "fx")
                    .add(real("scale", "any real").def(1.0))
                    .accept_open_reals()
                    .need("estimate"),
                [](const Config& c) -> std::unique_ptr<Stage> {
                  for (const auto& [name, value] : c.extras)
                    if (value.as_real() < 0) c.fail(name, fmt::format("'{}' must not be negative", name));
                  return std::make_unique<FakeStage>();
                });
  // ---- optimizers
  r->add<Optimizer>(schema(Kind::optimizer, "opt1")
                        .add(integer("maxit", "in [1, 10000]").def(50).in(Range::closed(1, 10000)))
                        .add(real("tol", "above 0").def(1e-6).in(Range::above(0))),
                    [](const Config&) -> std::unique_ptr<Optimizer> { return std::make_unique<FakeOptimizer>(); });
  r->add<Optimizer>(schema(Kind::optimizer, "opt2"),
                    [](const Config&) -> std::unique_ptr<Optimizer> { return std::make_unique<FakeOptimizer>(); });

  // ---- components that fail on purpose
  // picky: its factory rejects level 3 (the default) and negative items.
  r->add<Kernel>(schema(Kind::kernel, "picky")
                     .add(integer("level", "not 3").def(3))
                     .add(list("items", Type::real, "non-negative").def_spec("[]")),
                 [](const Config& c) -> std::unique_ptr<Kernel> {
                   if (c.integer("level") == 3) c.fail("level", "level 3 is not supported");
                   for (const auto& item : c.list("items"))
                     if (item.as_real() < 0) c.fail_at(item.where, "items must not be negative");
                   return std::make_unique<FakeKernel>();
                 });
  // pm: a model whose default kernel is picky (which fails), and which rejects n = 999 itself.
  r->add<Model>(schema(Kind::model, "pm")
                    .add(integer("n", "not 999").def(1))
                    .add(component("kernel", Kind::kernel, "a kernel").def_spec("picky"))
                    .provide("model"),
                [](const Config& c) -> std::unique_ptr<Model> {
                  if (c.integer("n") == 999) c.fail("n", "n = 999 is reserved");
                  if (c.integer("n") == 998) c.fail("", "pm cannot do 998");
                  return std::make_unique<FakeModel>(c.make<Kernel>("kernel"));
                });
  // Invalid defaults (plugin bugs the user must still see clearly).
  r->add<Kernel>(schema(Kind::kernel, "badk").add(real("x", "default is not even a value").def_spec("(")), make_kernel);
  r->add<Kernel>(schema(Kind::kernel, "badr").add(real("x", "default out of range").def_spec("-1").in(Range::above(0))),
                 make_kernel);
  r->add<Kernel>(schema(Kind::kernel, "cyc").add(component("inner", Kind::kernel, "names itself").def_spec("cyc")),
                 make_kernel);
  r->add<Model>(schema(Kind::model, "bm")
                    .add(component("kernel", Kind::kernel, "a default kernel whose default is bad").def_spec("badk"))
                    .provide("model"),
                [](const Config&) -> std::unique_ptr<Model> { return std::make_unique<FakeModel>(nullptr); });
  return r;
}

Registry& reg() {
  static const auto registry = test_registry();
  return *registry;
}

Action bind_as(Kind kind) {
  return [kind](const string& s) { (void)reg().bind_text(s, kind); };
}
const Action build = [](const string& s) { (void)Pipeline::build(s, reg()); };

// ------------------------------------------------------------------ parser: valid specs

const ast::Number& number_of(const ast::Value& v) {
  REQUIRE(std::holds_alternative<ast::Number>(v.data));
  return std::get<ast::Number>(v.data);
}

TEST_CASE("numbers: integers, signs, fractions, exponents") {
  struct Case {
    const char* text;
    bool integral;
    std::int64_t integer;
    double real;
  };
  const Case cases[] = {
      {"0", true, 0, 0.0},
      {"42", true, 42, 42.0},
      {"-7", true, -7, -7.0},
      {"+7", true, 7, 7.0},
      {"007", true, 7, 7.0},
      {"9223372036854775807", true, std::numeric_limits<std::int64_t>::max(), 9223372036854775807.0},
      {"-9223372036854775808", true, std::numeric_limits<std::int64_t>::min(), -9223372036854775808.0},
      {"1.5", false, 0, 1.5},
      {"-1.5", false, 0, -1.5},
      {".5", false, 0, 0.5},
      {"-.5", false, 0, -0.5},
      {"+.25", false, 0, 0.25},
      {"5.", false, 0, 5.0},
      {"1e3", false, 0, 1000.0},
      {"1E3", false, 0, 1000.0},
      {"1e+3", false, 0, 1000.0},
      {"1e-3", false, 0, 1e-3},
      {"-2.5e-3", false, 0, -2.5e-3},
      {"0.1", false, 0, 0.1},
      {"1.7976931348623157e308", false, 0, 1.7976931348623157e308},
      {"5e-324", false, 0, 5e-324},
      {"-0.0", false, 0, -0.0},
  };
  for (const auto& c : cases) {
    CAPTURE(c.text);
    const ast::Value v = ast::parse_value(c.text);
    const auto& n = number_of(v);
    CHECK(n.text == c.text);
    CHECK(n.integral == c.integral);
    if (c.integral) CHECK(n.integer == c.integer);
    CHECK(std::bit_cast<std::uint64_t>(n.real) == std::bit_cast<std::uint64_t>(c.real));
    CHECK(v.position == 0);
    CHECK(v.length == std::strlen(c.text));
  }
}

TEST_CASE("strings: both quotes, every escape, UTF-8") {
  struct Case {
    const char* text;
    const char* decoded;
  };
  const Case cases[] = {
      {"'abc'", "abc"},
      {"\"abc\"", "abc"},
      {"''", ""},
      {"\"\"", ""},
      {R"('it\'s')", "it's"},
      {R"("say \"hi\"")", "say \"hi\""},
      {R"("it's")", "it's"},
      {R"('say "hi"')", "say \"hi\""},
      {R"('\"')", "\""},
      {R"("\'")", "'"},
      {R"('a\\b')", "a\\b"},
      {R"('tab\there')", "tab\there"},
      {R"('line\nnext')", "line\nnext"},
      {"'a | b(c=[1, 2])'", "a | b(c=[1, 2])"},
      {"'h\xC3\xA9llo \xE6\xBC\xA2'", "h\xC3\xA9llo \xE6\xBC\xA2"},
  };
  for (const auto& c : cases) {
    CAPTURE(c.text);
    const ast::Value v = ast::parse_value(c.text);
    REQUIRE(std::holds_alternative<string>(v.data));
    CHECK(std::get<string>(v.data) == c.decoded);
    CHECK(v.length == std::strlen(c.text));
    // quote() prints a string back to text that decodes to the same string.
    const ast::Value back = ast::parse_value(ast::quote(c.decoded));
    CHECK(std::get<string>(back.data) == c.decoded);
  }
}

TEST_CASE("booleans, nested lists and nested calls, with positions") {
  const string spec = " [ true , false, [1, [ ]], 'x', f(a = g(b=[2,]), 3,), ]";
  const ast::Value v = ast::parse_value(spec);
  CHECK(v.position == 1);
  CHECK(v.length == spec.size() - 1);
  const auto& items = std::get<std::vector<ast::Value>>(v.data);
  REQUIRE(items.size() == 5);
  CHECK(std::get<bool>(items[0].data) == true);
  CHECK(std::get<bool>(items[1].data) == false);
  CHECK(spec.substr(items[1].position, items[1].length) == "false");
  const auto& inner = std::get<std::vector<ast::Value>>(items[2].data);
  REQUIRE(inner.size() == 2);
  CHECK(number_of(inner[0]).integer == 1);
  CHECK(std::get<std::vector<ast::Value>>(inner[1].data).empty());
  CHECK(spec.substr(inner[1].position, inner[1].length) == "[ ]");
  CHECK(std::get<string>(items[3].data) == "x");
  const auto& f = *std::get<std::shared_ptr<ast::Call>>(items[4].data);
  CHECK(f.name == "f");
  CHECK(f.has_parens);
  CHECK(spec.substr(f.position, f.length) == "f(a = g(b=[2,]), 3,)");
  CHECK(spec.substr(items[4].position, items[4].length) == "f(a = g(b=[2,]), 3,)");
  REQUIRE(f.args.size() == 2);
  REQUIRE(f.args[0].name);
  CHECK(*f.args[0].name == "a");
  CHECK(spec.substr(f.args[0].name_position, 1) == "a");
  const auto& g = *std::get<std::shared_ptr<ast::Call>>(f.args[0].value.data);
  CHECK(g.name == "g");
  CHECK(spec.substr(g.position, g.length) == "g(b=[2,])");
  CHECK(std::get<std::vector<ast::Value>>(g.args[0].value.data).size() == 1);
  CHECK_FALSE(f.args[1].name);
  CHECK(number_of(f.args[1].value).integer == 3);
}

TEST_CASE("calls: bare names, empty parentheses, dotted names") {
  const auto bare = ast::parse_call("tc");
  CHECK(bare.name == "tc");
  CHECK_FALSE(bare.has_parens);
  CHECK(bare.length == 2);
  const auto empty = ast::parse_call("tc( )");
  CHECK(empty.has_parens);
  CHECK(empty.args.empty());
  CHECK(empty.length == 5);
  const auto dotted = ast::parse_call("a.b_2.c3(x.y=1)");
  CHECK(dotted.name == "a.b_2.c3");
  CHECK(*dotted.args[0].name == "x.y");
}

TEST_CASE("pipelines: elements, whitespace of every kind, positions") {
  const string spec = "\t fir(n = 50,\r\n kernel=tc(),\n)|ls   |\tfx(lambda=-1e-3) \n";
  const auto p = ast::parse_pipeline(spec);
  REQUIRE(p.elements.size() == 3);
  CHECK(p.elements[0].name == "fir");
  CHECK(spec.substr(p.elements[0].position, p.elements[0].length) == "fir(n = 50,\r\n kernel=tc(),\n)");
  CHECK(p.elements[1].name == "ls");
  CHECK(spec.substr(p.elements[1].position, p.elements[1].length) == "ls");
  CHECK(p.elements[2].name == "fx");
  CHECK(number_of(p.elements[2].args[0].value).real == -1e-3);
  const auto& n = p.elements[0].args[0];
  CHECK(spec.substr(n.value.position, n.value.length) == "50");
  CHECK(spec.substr(n.name_position, 1) == "n");
}

TEST_CASE("DESIGN.md section 5 lines parse") {
  for (const char* spec : {
           "fir(n=100, kernel=dc) | ml(optimizer=ceres) | eb",
           "fir(n=100, kernel=dc) | ml(optimizer=ceres) | fbs(sampler=am)",
           "oe(order=bic(max=30)) | pem(optimizer=ceres)",
           "online(fir(n=80, kernel=tc), every=10, update=sgp)",
           "online(fir(n=100, kernel=tc), every=10, update=sgp, forget=ff(gamma=0.998))",
           "arx(n=30, kernel=ss) | ml(optimizer=ceres) | eb | stabilize(penalty(optimizer=ipopt))",
       }) {
    CAPTURE(spec);
    CHECK_NOTHROW((void)ast::parse_pipeline(spec));
  }
}

TEST_CASE("nesting up to 64 levels and specs up to 64 KiB are accepted") {
  string calls;
  for (int i = 0; i < 64; ++i) calls += "a(";
  calls += "b" + string(64, ')');
  CHECK_NOTHROW((void)ast::parse_pipeline(calls));
  const string lists = "a(x=" + string(63, '[') + string(63, ']') + ")";
  CHECK_NOTHROW((void)ast::parse_pipeline(lists));
  const string big = "a(s='" + string(64 * 1024 - 7, 'x') + "')";
  REQUIRE(big.size() == 64 * 1024);
  CHECK_NOTHROW((void)ast::parse_pipeline(big));
}

// ------------------------------------------------------------------ parser: errors

TEST_CASE("empty specs") {
  expect_error(parse_pipeline, "«»", {"empty spec"});
  expect_error(parse_pipeline, " \t\n «»", {"empty spec"});
  expect_error(parse_value, "«»", {"empty value"});
  expect_error(parse_call, "  «»", {"empty spec"});
}

TEST_CASE("strings: unterminated, bad escapes, control characters") {
  expect_error(parse_pipeline, "fir(s=«'abc»", {"unterminated string"});
  expect_error(parse_pipeline, "fir(s=«\"abc'»", {"unterminated string"});
  expect_error(parse_pipeline, "fir(s=«'ab\\»", {"unterminated string"});
  expect_error(parse_pipeline, "fir(s=«'ab\\'»", {"unterminated string"});
  expect_error(parse_pipeline, "fir(s='x«\\q»y')", {"unknown escape '\\q'"});
  expect_error(parse_pipeline, "fir(s='x«\\r»y')", {"unknown escape '\\r'"});
  expect_error(parse_pipeline, "fir(s='x«\\\n»y')", {"unknown escape", "byte 0x0a"});
  expect_error(parse_pipeline, "fir(s='x«\x01»y')", {"control character"});
  expect_error(parse_pipeline, "fir(s='x«\t»y')", {"control character"});
  expect_error(parse_pipeline, "fir(s='x«\n»y')", {"control character"});
}

TEST_CASE("unexpected characters") {
  expect_error(parse_pipeline, "fir(«;»)", {"unexpected character ';'"});
  expect_error(parse_pipeline, "fir «@» ls", {"unexpected character '@'"});
  expect_error(parse_pipeline, "fir(n=«\xC3»\xA9)", {"unexpected byte 0xc3", "ASCII"});
  expect_error(parse_pipeline, "fir«\x7f»", {"unexpected byte 0x7f"});
  expect_error(parse_pipeline, "fir(«=»1)", {"expected a value, found '='"});
  expect_error(parse_pipeline, "fir(«,»)", {"expected a value, found ','"});
  expect_error(parse_pipeline, "fir(n=«)»", {"expected a value, found ')'"});
  expect_error(parse_pipeline, "fir(n=1 «2»)", {"expected ',' or ')'", "found number 2"});
  expect_error(parse_pipeline, "fir(n=1«=»2)", {"expected ',' or ')'", "'='"});
  expect_error(parse_pipeline, "fir «)»", {"expected '|' or the end of the spec, found ')'"});
  expect_error(parse_pipeline, "fir «ls»", {"expected '|' or the end of the spec, found 'ls'"});
  expect_error(parse_pipeline, "«9»", {"expected a component name, found number 9"});
  expect_error(parse_pipeline, "«'fir'»", {"expected a component name, found a string"});
  expect_error(parse_pipeline, "«true»", {"found the boolean true"});
  expect_error(parse_pipeline, "fir(x=true«(»))", {"'true' is a boolean and takes no arguments"});
  expect_error(parse_value, "1 «2»", {"expected the end of the value, found number 2"});
  expect_error(parse_call, "fir «|» ls", {"a single component", "not a pipeline"});
}

TEST_CASE("missing closing brackets and dangling pipes") {
  expect_error(parse_pipeline, "fir(n=50«»", {"expected ',' or ')' after an argument of 'fir', found the end"});
  expect_error(parse_pipeline, "fir(n=50, «»", {"expected a value, found the end"});
  expect_error(parse_pipeline, "fir(«»", {"expected a value, found the end"});
  expect_error(parse_pipeline, "fir(n=50 «ls»", {"expected ',' or ')'", "found 'ls'"});
  expect_error(parse_pipeline, "fir(x=[1, 2«»", {"expected ',' or ']' in a list, found the end"});
  expect_error(parse_pipeline, "fir(x=[1, 2«)»", {"expected ',' or ']'", "found ')'"});
  expect_error(parse_pipeline, "fir |«»", {"expected a component after '|'"});
  expect_error(parse_pipeline, "fir | ls |  \n«»", {"expected a component after '|'"});
  expect_error(parse_pipeline, "«|» ls", {"expected a component name, found '|'"});
  expect_error(parse_pipeline, "fir |«|» ls", {"expected a component name, found '|'"});
}

TEST_CASE("malformed numbers") {
  expect_error(parse_pipeline, "fir(n=«1e»)", {"expected digits in the exponent"});
  expect_error(parse_pipeline, "fir(n=«1e+»)", {"expected digits in the exponent"});
  expect_error(parse_pipeline, "fir(n=«1.2.3»)", {"malformed number '1.2.3'"});
  expect_error(parse_pipeline, "fir(n=«12abc»)", {"malformed number '12abc'"});
  expect_error(parse_pipeline, "fir(n=«1e5x»)", {"malformed number '1e5x'"});
  expect_error(parse_pipeline, "fir(n=«1_000»)", {"malformed number '1_000'"});
  expect_error(parse_pipeline, "fir(n=«0x10»)", {"malformed number '0x10'"});
  expect_error(parse_pipeline, "fir(n=«-»)", {"expected a number"});
  expect_error(parse_pipeline, "fir(n=«.»)", {"expected a number"});
  expect_error(parse_pipeline, "fir(n=«+»-1)", {"expected a number"});
  expect_error(parse_pipeline, "fir(n=«-.»)", {"expected a number"});
}

TEST_CASE("numbers out of range") {
  expect_error(parse_pipeline, "fir(n=«9223372036854775808»)", {"integer 9223372036854775808 is out of range"});
  expect_error(parse_pipeline, "fir(n=«-9223372036854775809»)", {"is out of range"});
  expect_error(parse_pipeline, "fir(n=«99999999999999999999999»)", {"is out of range"});
  expect_error(parse_pipeline, "fir(x=«1e999»)", {"number 1e999 is out of range"});
  expect_error(parse_pipeline, "fir(x=«-1.5e400»)", {"is out of range"});
}

TEST_CASE("names are case-sensitive and a difference of case gets a suggestion") {
  // Upper case is valid syntax (parameters follow the thesis: bank(N=500)).
  CHECK_NOTHROW((void)ast::parse_pipeline("Fir(N=1) | Ls.Tol"));
  // Component names are lower case, so the binder points at the name and suggests it.
  auto& registry = Registry::instance();
  const auto expect_build_error = [&](const string& marked, const std::vector<string>& parts) {
    const Marked m = mark(marked);
    try {
      (void)Pipeline::build(m.spec, registry);
      FAIL("no error for " << m.spec);
    } catch (const SpecError& e) {
      CHECK(e.position() == m.position);
      CHECK(e.length() == m.length);
      for (const auto& part : parts) CHECK_MESSAGE(e.message().find(part) != string::npos, e.message());
    }
  };
  expect_build_error("«Fir»(n=1) | ls", {"unknown model or stage 'Fir'", "did you mean 'fir'?"});
  expect_build_error("«FIR»(n=1) | ls", {"did you mean 'fir'?"});
  expect_build_error("fir(«N»=1) | ls", {"'fir' has no parameter 'N'", "did you mean 'n'?"});
  expect_build_error("fir(kernel=«TC») | ls", {"did you mean 'tc'?"});
}

TEST_CASE("invalid names") {
  expect_error(parse_pipeline, "«_x»", {"invalid name '_x'", "start with a letter"});
  expect_error(parse_pipeline, "«a..b»", {"invalid name 'a..b'"});
  expect_error(parse_pipeline, "«a.»", {"invalid name 'a.'"});
  expect_error(parse_pipeline, "fir | «ls.2»", {"invalid name 'ls.2'"});
  Marked m = mark("«_X»");
  try {
    (void)ast::parse_pipeline(m.spec);
    FAIL("no error");
  } catch (const SpecError& e) {
    CHECK(e.message().find("did you mean") == string::npos);
  }
}

TEST_CASE("nesting deeper than 64 levels") {
  string calls;
  for (int i = 0; i < 64; ++i) calls += "a(";
  expect_error(parse_pipeline, calls + "a«(»b" + string(65, ')'), {"nests deeper than 64 levels"});
  const string lists = "a(x=" + string(63, '[') + "«[»" + string(64, ']') + ")";
  expect_error(parse_pipeline, lists, {"nests deeper than 64 levels"});
  string mixed = "a(";  // level 1
  for (int i = 0; i < 31; ++i) mixed += "[b(";  // levels 2..63
  expect_error(parse_pipeline, mixed + "[b«(»", {"nests deeper"});
  // Far deeper input fails the same way (no stack exhaustion).
  expect_error(parse_value, string(64, '[') + "«[»" + string(60000, '['), {"nests deeper"});
}

TEST_CASE("specs longer than 64 KiB") {
  const string big = "a(s='" + string(64 * 1024 - 6, 'x') + "')";
  REQUIRE(big.size() == 64 * 1024 + 1);
  try {
    (void)ast::parse_pipeline(big);
    FAIL("no error");
  } catch (const SpecError& e) {
    CHECK(e.message().find("spec is too long (65537 bytes; at most 65536)") != string::npos);
    CHECK(e.position() == 0);
    CHECK(e.spec().size() <= 200);  // the report shows the start of the spec only
    CHECK(lines_of(e.report()).size() == 3);
  }
}

TEST_CASE("the caret counts columns, not bytes, after UTF-8 text in a string") {
  const string spec = "fir(s='h\xC3\xA9', n=)";  // é is two bytes, one column
  try {
    (void)ast::parse_pipeline(spec);
    FAIL("no error");
  } catch (const SpecError& e) {
    CHECK(e.position() == spec.find(')'));
    const auto lines = lines_of(e.report());
    REQUIRE(lines.size() == 3);
    CHECK(lines[2] == "  " + string(e.position() - 1, ' ') + "^");
  }
}

// ------------------------------------------------------------------ binder

std::shared_ptr<const Config> bound(const string& text, Kind kind) { return reg().bind_text(text, kind); }

TEST_CASE("the binder fills in defaults in schema order and prints the canonical form") {
  CHECK(bound("mdl", Kind::model)->canonical() ==
        "mdl(n=10, kernel=sk(scale=1.0, flag=false), mode=fast, label='x', tol=0.5, gains=[])");
  CHECK(bound("tc", Kind::kernel)->canonical() == "tc");
  CHECK(bound("tc()", Kind::kernel)->canonical() == "tc");
  CHECK(bound("opt2", Kind::optimizer)->canonical() == "opt2");
  // Optional parameters that are not given are absent.
  CHECK(bound("mm(1, 0.5)", Kind::model)->canonical() == "mm(order=1, rate=0.5)");
  CHECK_FALSE(bound("mm(1, 0.5)", Kind::model)->has("note"));
  CHECK(bound("mm(1, 0.5, 'hi')", Kind::model)->string("note") == "hi");
  CHECK(bound("sum([tc])", Kind::kernel)->canonical() == "sum(parts=[tc])");
  CHECK(bound("st", Kind::stage)->canonical() ==
        "st(iters=100, method=grad, kernels=[], optimizer=opt1(maxit=50, tol=1e-06))");
}

TEST_CASE("every parameter type binds to its typed value") {
  const auto c = bound("mdl(7, my.kern(shape='peaked'), exact, label=\"it's\", tol=1, gains=[1, -2.5, 3e2,])",
                       Kind::model);
  CHECK(c->integer("n") == 7);
  CHECK(std::holds_alternative<std::int64_t>(c->at("n").data));
  const Config& k = c->component("kernel");
  CHECK(k.name() == "my.kern");
  CHECK(k.kind() == Kind::kernel);
  CHECK(k.real("width") == 0.5);
  CHECK(std::get<Symbol>(k.at("shape").data).name == "peaked");
  CHECK(c->string("mode") == "exact");
  CHECK(c->string("label") == "it's");
  CHECK(std::holds_alternative<double>(c->at("tol").data));  // an integer given for a real becomes a real
  CHECK(c->real("tol") == 1.0);
  const auto& gains = c->list("gains");
  REQUIRE(gains.size() == 3);
  CHECK(gains[0].as_real() == 1.0);
  CHECK(gains[1].as_real() == -2.5);
  CHECK(gains[2].as_real() == 300.0);
  CHECK(c->canonical() == "mdl(n=7, kernel=my.kern(width=0.5, shape=peaked), mode=exact, label='it\\'s', tol=1.0, "
                          "gains=[1.0, -2.5, 300.0])");
  const auto s = bound("st(kernels=[tc, sk(2), sum([tc, my.kern])], verbose=true)", Kind::stage);
  CHECK(s->list("kernels").size() == 3);
  CHECK(s->list("kernels")[2].as_component().list("parts")[1].as_component().name() == "my.kern");
  CHECK(s->boolean("verbose"));
  const auto f = bound("fx(2, lambda=1, u1.beta=-3e-2)", Kind::stage);
  REQUIRE(f->extras.size() == 2);
  CHECK(f->extras[0].first == "lambda");
  CHECK(f->extras[1].second.as_real() == -3e-2);
  CHECK(f->canonical() == "fx(scale=2.0, lambda=1.0, u1.beta=-0.03)");
}

TEST_CASE("Config equality sees every difference") {
  const auto base = bound("mdl(n=2)", Kind::model);
  CHECK(*base == *bound("mdl(2, sk, fast)", Kind::model));
  CHECK_FALSE(*base == *bound("mdl(n=3)", Kind::model));
  CHECK_FALSE(*base == *bound("mdl(n=2, kernel=sk(scale=2))", Kind::model));
  CHECK_FALSE(*base == *bound("mdl(n=2, kernel=tc)", Kind::model));
  CHECK_FALSE(*base == *bound("mdl(n=2, label='y')", Kind::model));
  CHECK_FALSE(*base == *bound("mdl(n=2, gains=[0])", Kind::model));
  CHECK_FALSE(*base == *bound("mdl(n=2, mode=exact)", Kind::model));
  CHECK_FALSE(*bound("fx(lambda=1)", Kind::stage) == *bound("fx(lambda=2)", Kind::stage));
  CHECK_FALSE(*bound("fx(lambda=1)", Kind::stage) == *bound("fx(beta=1)", Kind::stage));
  CHECK_FALSE(*bound("mm(1, 0.5)", Kind::model) == *bound("mm(1, 0.5, 'n')", Kind::model));
}

TEST_CASE("unknown components: did you mean, or the known names") {
  expect_error(build, "«lss»", {"unknown model or stage 'lss' (did you mean 'ls'?)"});
  expect_error(build, "mdl | «stt»", {"did you mean 'st'?"});
  expect_error(build, "«zzzzzz»", {"unknown model or stage 'zzzzzz' (known: ", "see 'bayesid plugins'"});
  expect_error(bind_as(Kind::model), "mdl(kernel=«skk»)", {"unknown kernel 'skk' (did you mean 'sk'?)"});
  expect_error(bind_as(Kind::model), "mdl(kernel=sum([tc, «qqqqqq»]))", {"unknown kernel 'qqqqqq' (known: "});
  expect_error(bind_as(Kind::stage), "st(optimizer=«opt»)", {"did you mean 'opt1' or 'opt2'?"});
  // An empty registry says where plugins come from.
  Registry empty;
  expect_error([&](const string& s) { (void)Pipeline::build(s, empty); }, "«fir»", {"none is registered"});
}

TEST_CASE("a name of the wrong kind") {
  expect_error(build, "«tc»", {"'tc' is a kernel, but a model or stage is expected here"});
  expect_error(build, "mdl | «opt1»(maxit=3)", {"'opt1' is an optimizer, but a model or stage is expected here"});
  expect_error(bind_as(Kind::model), "mdl(kernel=«opt1»)", {"'opt1' is an optimizer, but a kernel is expected here"});
  expect_error(bind_as(Kind::model), "mdl(kernel=«mm»(1, 0))", {"'mm' is a model, but a kernel is expected here"});
  expect_error(bind_as(Kind::stage), "st(optimizer=«ls»)", {"'ls' is a stage, but an optimizer is expected here"});
}

TEST_CASE("parameters: unknown, twice, positional after named, too many") {
  expect_error(build, "mdl(«nn»=3)", {"'mdl' has no parameter 'nn' (did you mean 'n'?)"});
  expect_error(build, "mdl(«lable»='a')", {"did you mean 'label'?"});
  expect_error(build, "mdl(«zzzzz»=1)", {"'mdl' has no parameter 'zzzzz' (its parameters: n, kernel, mode, label"});
  expect_error(bind_as(Kind::optimizer), "opt2(«x»=1)", {"'opt2' has no parameter 'x' ('opt2' takes no parameters)"});
  expect_error(build, "mdl(n=1, «n»=2)", {"parameter 'n' is given twice"});
  expect_error(build, "mdl(5, sk, «n»=2)", {"parameter 'n' is given twice"});
  expect_error(build, "mdl | ls | fx(lambda=1, «lambda»=2)", {"parameter 'lambda' is given twice"});
  expect_error(build, "mdl(n=1, «sk»)", {"a positional argument cannot follow a named one"});
  expect_error(build, "mdl(n=1, «[1, 2]»)", {"a positional argument cannot follow a named one"});
  expect_error(bind_as(Kind::optimizer), "opt1(1, 2.0, «3»)", {"'opt1' takes 2 arguments, got more"});
  expect_error(bind_as(Kind::optimizer), "opt2(«'x'»)", {"'opt2' takes 0 arguments, got more"});
  expect_error(bind_as(Kind::kernel), "sk(1, «sk»=2)", {"no parameter 'sk'"});
}

TEST_CASE("missing required parameters") {
  expect_error(build, "«mm(rate=0.5)»", {"'mm' needs parameter 'order' (int): any integer (required)"});
  expect_error(build, "«mm»", {"'mm' needs parameter 'order'"});
  expect_error(build, "«mm(order=3)»", {"'mm' needs parameter 'rate' (real in [0, 1))"});
  expect_error(bind_as(Kind::model), "mdl(kernel=«sum»)", {"'sum' needs parameter 'parts' (list<kernel> in [1, 3])"});
  expect_error(bind_as(Kind::model), "mdl(kernel=«sum( )»)", {"'sum' needs parameter 'parts'"});
}

TEST_CASE("type mismatches") {
  const Action model = bind_as(Kind::model), stage = bind_as(Kind::stage);
  expect_error(model, "mdl(n=«1.5»)", {"parameter 'n' of 'mdl' must be an integer, got 1.5"});
  expect_error(model, "mdl(n=«1e3»)", {"must be an integer, got 1e3"});
  expect_error(model, "mdl(n=«'5'»)", {"must be an integer, got the string '5'"});
  expect_error(model, "mdl(n=«true»)", {"must be an integer, got true"});
  expect_error(model, "mdl(n=«[5]»)", {"must be an integer, got a list"});
  expect_error(model, "mdl(tol=«'x'»)", {"parameter 'tol' of 'mdl' must be a number, got the string 'x'"});
  expect_error(model, "mdl(tol=«inf»)", {"must be a number, got 'inf'"});
  expect_error(model, "mdl(tol=«sk»)", {"must be a number, got 'sk'"});
  expect_error(stage, "st(verbose=«1»)", {"parameter 'verbose' of 'st' must be true or false, got 1"});
  expect_error(stage, "st(verbose=«'true'»)", {"must be true or false, got the string 'true'"});
  expect_error(model, "mdl(label=«abc»)", {"parameter 'label' of 'mdl' must be a quoted string, got 'abc'"});
  expect_error(model, "mdl(label=«2»)", {"must be a quoted string, got 2"});
  expect_error(model, "mdl(mode=«3»)", {"parameter 'mode' of 'mdl' must be one of fast, exact, auto_tune, got 3"});
  expect_error(model, "mdl(mode=«fast()»)", {"must be one of fast, exact, auto_tune, got 'fast'"});
  expect_error(model, "mdl(gains=«1»)", {"parameter 'gains' of 'mdl' must be a list [...], got 1"});
  expect_error(model, "mdl(gains=[1, «'a'»])", {"parameter 'gains' of 'mdl' must be a number, got the string 'a'"});
  expect_error(model, "mdl(kernel=«3»)", {"parameter 'kernel' of 'mdl' must be a kernel, got 3"});
  expect_error(model, "mdl(kernel=«'sk'»)", {"must be a kernel, got the string 'sk' (name it without quotes: kernel=sk)"});
  expect_error(model, "mdl(kernel=«[sk]»)", {"must be a kernel, got a list"});
  expect_error(stage, "st(kernels=[sk, «1»])", {"parameter 'kernels' of 'st' must be a kernel, got 1"});
  expect_error(stage, "st(kernels=«sk»)", {"must be a list [...], got 'sk'"});
  expect_error(stage, "fx(lambda=«'a'»)", {"'fx' expects a number for 'lambda'"});
  expect_error(stage, "fx(lambda=«[1]»)", {"'fx' expects a number for 'lambda'"});
}

TEST_CASE("values out of range") {
  const Action model = bind_as(Kind::model);
  expect_error(model, "mdl(n=«0»)", {"parameter 'n' of 'mdl' must be in [1, 1000], got 0"});
  expect_error(model, "mdl(n=«1001»)", {"must be in [1, 1000], got 1001"});
  expect_error(model, "mdl(n=«-9223372036854775808»)", {"must be in [1, 1000]"});
  CHECK_NOTHROW((void)bound("mdl(n=1000, tol=1)", Kind::model));  // closed bounds include the end points
  expect_error(model, "mdl(tol=«0.0»)", {"parameter 'tol' of 'mdl' must be in (0, 1], got 0.0"});
  expect_error(model, "mdl(tol=«-0»)", {"must be in (0, 1], got -0"});
  expect_error(model, "mdl(tol=«1.0000001»)", {"must be in (0, 1], got 1.0000001"});
  CHECK_NOTHROW((void)bound("mm(1, rate=0)", Kind::model));
  expect_error(model, "mm(1, rate=«1»)", {"parameter 'rate' of 'mm' must be in [0, 1), got 1"});
  expect_error(bind_as(Kind::kernel), "sk(scale=«0»)", {"must be in (0, inf), got 0"});
  expect_error(bind_as(Kind::kernel), "sk(«-1e-300»)", {"must be in (0, inf), got -1e-300"});
  expect_error(bind_as(Kind::stage), "st(iters=«-1»)", {"must be in [0, inf), got -1"});
  expect_error(model, "mdl(gains=«[1, 2, 3, 4]»)",
               {"parameter 'gains' of 'mdl' needs a list with a length in [0, 3], got 4 items"});
  expect_error(bind_as(Kind::kernel), "sum(parts=«[]»)", {"needs a list with a length in [1, 3], got 0 items"});
  expect_error(bind_as(Kind::kernel), "sum(«[tc, tc, tc, tc]»)", {"got 4 items"});
  expect_error(bind_as(Kind::kernel), "sum([tc], weights=«[1, 2, 3, 4]»)", {"got 4 items"});
}

TEST_CASE("enumeration values with suggestions") {
  const Action model = bind_as(Kind::model);
  expect_error(model, "mdl(mode=«fsat»)",
               {"'fsat' is not a valid value of 'mode' (choose 'fast', 'exact' or 'auto_tune') (did you mean 'fast'?)"});
  expect_error(model, "mdl(mode=«'exakt'»)", {"'exakt' is not a valid value", "did you mean 'exact'?"});
  expect_error(model, "mdl(mode=«auto»)", {"did you mean 'auto_tune'?"});
  // A quoted value is echoed escaped: a newline in it must not break the caret block (found by fuzz_bind).
  expect_error(model, "mdl(mode=«'fa\\nst\\t'»)", {"'fa\\nst\\t' is not a valid value of 'mode'"});
  expect_error(model, "mdl(mode=«qqqqqq»)", {"'qqqqqq' is not a valid value of 'mode' (choose 'fast', 'exact' or "
                                             "'auto_tune')"});
  CHECK(bound("mdl(mode='auto_tune')", Kind::model)->string("mode") == "auto_tune");
  CHECK(bound("mdl(mode=\"exact\")", Kind::model)->canonical().find("mode=exact") != string::npos);
}

TEST_CASE("an invalid default is reported at the component that has it") {
  expect_error(bind_as(Kind::kernel), "«badk»", {"default '(' of parameter 'x' of 'badk' is invalid: expected a value"});
  expect_error(bind_as(Kind::model), "mdl(n=2, kernel=«badk»)", {"of 'badk' is invalid"});
  expect_error(bind_as(Kind::kernel), "«badr»(  )",
               {"default '-1' of parameter 'x' of 'badr' is invalid: parameter 'x' of 'badr' must be in (0, inf)"});
  // A default of a default: the chain is named, the caret is under the user's text.
  expect_error(build, "mdl | «bm»", {"default 'badk' of parameter 'kernel' of 'bm' is invalid: default '(' of"});
  // Overriding the bad default is fine.
  CHECK_NOTHROW((void)bound("badk(x=1)", Kind::kernel));
  // A default that names its own component is cut off instead of recursing forever.
  expect_error(bind_as(Kind::kernel), "«cyc»", {"defaults of 'cyc' nest deeper than", "does a default name its own"});
  expect_error(bind_as(Kind::model), "mdl(kernel=«cyc»)", {"nest deeper"});
  CHECK(bound("cyc(inner=tc)", Kind::kernel)->canonical() == "cyc(inner=tc)");
}

TEST_CASE("binder errors point into the whole pipeline") {
  expect_error(build, "mdl | st(optimizer=opt1(maxit=«0»))", {"parameter 'maxit' of 'opt1' must be in [1, 10000]"});
  expect_error(build, "mdl(kernel=sum([tc, sk(flag=«1»)])) | ls", {"parameter 'flag' of 'sk' must be true or false"});
  expect_error(build, "mdl\n|\tls(tol=«1»)", {"must be in [0, 1)"});
}

// ------------------------------------------------------------------ Config::fail

// Binds `marked` (without the marks) as a stage and expects `fail` to throw at the mark.
void caret_at(std::string_view marked, const std::function<void(const Config&)>& fail) {
  const Marked m = mark(marked);
  const auto c = reg().bind_text(m.spec, Kind::stage);
  expect_error([&](const string&) { fail(*c); }, marked, {"failed here"});
}

TEST_CASE("Config::fail points at the parameter's value, or at the component for defaults") {
  caret_at("st(iters=«12»)", [](const Config& c) { c.fail("iters", "failed here"); });
  caret_at("st(3, «newton»)", [](const Config& c) { c.fail("method", "failed here"); });
  caret_at("«st»(iters=3)", [](const Config& c) { c.fail("method", "failed here"); });    // a default
  caret_at("«st»", [](const Config& c) { c.fail("optimizer", "failed here"); });         // a default component
  caret_at("«st»", [](const Config& c) { c.fail("", "failed here"); });                  // the component itself
  caret_at("«st»(iters=3)", [](const Config& c) { c.fail("verbose", "failed here"); });  // optional, not given
  caret_at("  «st»  ", [](const Config& c) { c.fail("no_such_param", "failed here"); });
  // fail_at: a list element; an extra named real (open_reals) by name.
  caret_at("st(kernels=[tc, «sk(2)»])", [](const Config& c) { c.fail_at(c.list("kernels")[1].where, "failed here"); });
  caret_at("fx(1, beta=0, lambda=«-1»)", [](const Config& c) { c.fail("lambda", "failed here"); });
  // A nested component's own parameters, given and defaulted.
  caret_at("st(optimizer=opt1(maxit=«7»))", [](const Config& c) { c.component("optimizer").fail("maxit", "failed here"); });
  caret_at("st(optimizer=«opt1»(maxit=7))", [](const Config& c) { c.component("optimizer").fail("tol", "failed here"); });
  // A component that is itself a default points at the component whose default it is.
  caret_at("«st»", [](const Config& c) { c.component("optimizer").fail("maxit", "failed here"); });
  caret_at("«st»(iters=1)", [](const Config& c) { c.component("optimizer").fail("", "failed here"); });
}

TEST_CASE("a factory's Config::fail reaches the user as a caret in the pipeline spec") {
  expect_error(build, "pm(kernel=picky(level=«3»)) | ls", {"level 3 is not supported"});
  expect_error(build, "pm(kernel=«picky») | ls", {"level 3 is not supported"});
  expect_error(build, "«pm» | ls", {"level 3 is not supported"});
  expect_error(build, "pm(kernel=picky(level=1, items=[1, «-2», 3]))", {"items must not be negative"});
  expect_error(build, "pm(n=«999», kernel=tc)", {"n = 999 is reserved"});
  expect_error(build, "«pm»(n=998, kernel=tc)", {"pm cannot do 998"});
  expect_error(build, "mdl | ls | fx(1, beta=0, lambda=«-1»)", {"'lambda' must not be negative"});
  CHECK_NOTHROW((void)Pipeline::build("pm(kernel=picky(level=1, items=[0, 2])) | ls", reg()));
}

// ------------------------------------------------------------------ needs and provides

TEST_CASE("the pipeline checks that each element's needs come before it") {
  expect_error([](const string& s) { (void)Pipeline::build(s, Registry::instance()); }, "«ls»",
               {"'ls' needs a model before it (start the pipeline with a model, e.g. 'fir(n=50) | ...')"});
  expect_error(build, "«ls»", {"'ls' needs a model before it"});
  expect_error(build, "«st» | mdl", {"'st' needs a model before it"});
  expect_error(build, "mdl | «fx»", {"'fx' needs estimate before it (put 'ls' or 'st' before it)"});
  expect_error(build, "mdl | «fx» | ls", {"'fx' needs estimate before it"});
  CHECK(Pipeline::build("mdl | ls | fx", reg()).elements().size() == 3);
  const auto p = Pipeline::build("mm(1, 0) | st | fx(lambda=2)", reg());
  REQUIRE(p.elements().size() == 3);
  CHECK(p.elements()[0].model);
  CHECK(p.elements()[1].stage);
  CHECK(p.canonical() == "mm(order=1, rate=0.0) | st(iters=100, method=grad, kernels=[], optimizer=opt1(maxit=50, "
                         "tol=1e-06)) | fx(scale=1.0, lambda=2.0)");
  // explain: the canonical spec, then each parameter, defaults marked.
  const auto lines = lines_of(p.explain());
  CHECK(lines[0] == p.canonical());
  CHECK(std::find(lines.begin(), lines.end(), "     order = 1") != lines.end());
  CHECK(std::find(lines.begin(), lines.end(), "     iters = 100  (default)") != lines.end());
}

// ------------------------------------------------------------------ random specs and canonical form

// Builds random valid specs from a registry's schemas, together with the canonical
// text each must print as: every parameter in schema order, defaults filled in.
// The expected text of a user value comes from the value the generator chose, not
// from the parser; only default texts are parsed (with ast::parse_value) to expand them.
class Generator {
 public:
  struct Out {
    string text;
    string canonical;
  };

  Generator(const Registry& registry, std::uint64_t seed, std::set<string> allowed = {})
      : registry_(registry), rng_(seed), allowed_(std::move(allowed)) {}

  bool chance(double p) { return std::uniform_real_distribution<double>(0, 1)(rng_) < p; }
  std::size_t below(std::size_t n) { return std::uniform_int_distribution<std::size_t>(0, n - 1)(rng_); }
  template <class T>
  const T& pick(const std::vector<T>& items) {
    return items[below(items.size())];
  }

  string ws() {
    static const std::vector<string> blanks = {"", "", "", " ", " ", "  ", "\t", "\n", " \r\n ", "\t \t"};
    return pick(blanks);
  }

  std::vector<const Registry::Entry*> entries(Kind kind, int depth) const {
    std::vector<const Registry::Entry*> all, shallow;
    for (const auto* e : registry_.entries(kind)) {
      if (!allowed_.empty() && !allowed_.count(e->schema.name)) continue;
      all.push_back(e);
      const bool nests = std::any_of(e->schema.params.begin(), e->schema.params.end(), [](const ParamSpec& p) {
        return p.required() && (p.type == Type::component || (p.type == Type::list && p.element == Type::component));
      });
      if (!nests) shallow.push_back(e);
    }
    return depth >= 3 && !shallow.empty() ? shallow : all;
  }

  bool has(Kind kind) const { return !entries(kind, 0).empty(); }

  Out call(Kind kind, int depth) { return call(*pick(entries(kind, depth)), depth); }

  Out call(const Registry::Entry& entry, int depth) {
    const Schema& schema = entry.schema;
    const std::size_t n = schema.params.size();
    std::vector<bool> include(n);
    for (std::size_t i = 0; i < n; ++i) include[i] = schema.params[i].required() || chance(0.5);
    std::size_t leading = 0;
    while (leading < n && include[leading]) ++leading;
    const std::size_t positional = below(leading + 1);

    std::vector<Out> values(n);
    for (std::size_t i = 0; i < n; ++i)
      if (include[i]) values[i] = value(schema.params[i], depth);
    std::vector<string> args;
    for (std::size_t i = 0; i < positional; ++i) args.push_back(values[i].text);
    // Named arguments (and extras) in random order; extras print in spec order.
    std::vector<std::pair<string, Out>> named;
    for (std::size_t i = positional; i < n; ++i)
      if (include[i]) named.emplace_back(schema.params[i].name, values[i]);
    if (schema.open_reals) {
      for (const char* extra : {"lambda", "beta", "u1.lambda", "y.c"})
        if (!schema.find(extra) && chance(0.3)) named.emplace_back(extra, real(ParamSpec{}.min(0)));
    }
    std::shuffle(named.begin(), named.end(), rng_);
    std::vector<std::pair<string, string>> extras;
    for (const auto& [name, v] : named) {
      args.push_back(name + ws() + "=" + ws() + v.text);
      if (!schema.find(name)) extras.emplace_back(name, v.canonical);
    }

    Out out;
    out.text = schema.name;
    if (args.empty()) {
      out.text += pick(std::vector<string>{"", "()", "( )"});
    } else {
      out.text += ws() + "(" + ws();
      for (std::size_t i = 0; i < args.size(); ++i) out.text += (i ? ws() + "," + ws() : "") + args[i];
      out.text += (chance(0.2) ? ws() + "," : "") + ws() + ")";
    }
    std::vector<string> canonical;
    for (std::size_t i = 0; i < n; ++i) {
      const ParamSpec& p = schema.params[i];
      if (include[i])
        canonical.push_back(p.name + "=" + values[i].canonical);
      else if (p.default_text)
        canonical.push_back(p.name + "=" + expand(p, ast::parse_value(*p.default_text)));
    }
    for (const auto& [name, c] : extras) canonical.push_back(name + "=" + c);
    out.canonical = canonical.empty() ? schema.name : schema.name + "(" + join(canonical) + ")";
    return out;
  }

  Out value(const ParamSpec& p, int depth) {
    switch (p.type) {
      case Type::integer: return integer(p);
      case Type::real: return real(p);
      case Type::boolean: {
        const bool b = chance(0.5);
        return {b ? "true" : "false", b ? "true" : "false"};
      }
      case Type::string: return text();
      case Type::enumeration: {
        const string& c = pick(p.choices);
        return {pick(std::vector<string>{c, c, "'" + c + "'", "\"" + c + "\""}), c};
      }
      case Type::list: {
        ParamSpec element = p;
        element.type = p.element;
        element.range = Range{};
        std::size_t length = 0;
        do length = below(5);
        while (!p.range.contains(static_cast<double>(length)));
        Out out{string("[").append(ws()), "["};
        for (std::size_t i = 0; i < length; ++i) {
          const Out item = value(element, depth + 1);
          out.text += (i ? ws() + "," + ws() : "") + item.text;
          out.canonical += (i ? ", " : "") + item.canonical;
        }
        out.text += (length && chance(0.2) ? ws() + "," : "") + ws() + "]";
        out.canonical += "]";
        return out;
      }
      case Type::component: return call(p.component_kind, depth + 1);
    }
    FAIL("unknown type");
    return {};
  }

  Out integer(const ParamSpec& p) {
    constexpr auto lo64 = std::numeric_limits<std::int64_t>::min(), hi64 = std::numeric_limits<std::int64_t>::max();
    std::int64_t x = 0;
    for (int tries = 0;; ++tries) {
      REQUIRE(tries < 10000);
      switch (below(4)) {
        case 0: x = std::uniform_int_distribution<std::int64_t>(-5, 20)(rng_); break;
        case 1: x = std::uniform_int_distribution<std::int64_t>(-100000, 100000)(rng_); break;
        case 2: x = chance(0.5) ? lo64 : hi64; break;
        default: x = std::uniform_int_distribution<std::int64_t>(p.range.lo ? static_cast<std::int64_t>(*p.range.lo) : -1000,
                                                                p.range.hi ? static_cast<std::int64_t>(*p.range.hi) : 1000)(rng_);
      }
      if (p.range.contains(static_cast<double>(x))) break;
    }
    string t = fmt::format("{}", x);
    if (x >= 0 && chance(0.2)) t.insert(0, "00");
    if (x >= 0 && chance(0.2)) t.insert(0, 1, '+');
    return {t, fmt::format("{}", x)};
  }

  Out real(const ParamSpec& p) {
    double x = 0;
    for (int tries = 0;; ++tries) {
      REQUIRE(tries < 10000);
      switch (below(4)) {
        case 0: {
          const double lo = p.range.lo.value_or(-1000), hi = p.range.hi.value_or(1000);
          x = std::uniform_real_distribution<double>(lo, hi)(rng_);
          break;
        }
        case 1: {
          static const std::vector<double> specials = {0.0,    -0.0,  0.5,    1.0,     -1.0,    0.1,
                                                       5e-324, 1e-300, 1e22,  1e21,    123456789.0,
                                                       1.7976931348623157e308, 2.2250738585072014e-308};
          x = pick(specials) * (chance(0.5) ? 1 : -1);
          break;
        }
        case 2: x = std::uniform_int_distribution<int>(-1000, 1000)(rng_); break;
        default: x = std::bit_cast<double>(rng_());  // any finite double
      }
      if (std::isfinite(x) && p.range.contains(x)) break;
    }
    // Many spellings of the same double.
    string t;
    switch (below(6)) {
      case 0: t = ast::format_real(x); break;
      case 1: t = fmt::format("{:.17g}", x); break;
      case 2: t = fmt::format("{:.17e}", x); break;
      case 3: t = fmt::format("{:.17E}", x); break;
      case 4:
        t = (x == std::floor(x) && std::fabs(x) < 1e15 && !std::signbit(x)) ? fmt::format("{}", static_cast<std::int64_t>(x))
                                                                            : ast::format_real(x);
        break;
      default: t = fmt::format("{:.17g}", x); if (t.find_first_of(".e") == string::npos) t += ".";
    }
    // "-0" would be the integer 0: a negative zero needs a '.' or an exponent.
    if (x == 0 && std::signbit(x)) t = pick(std::vector<string>{"-0.0", "-0.", "-.0", "-0e0", "-0E+5"});
    const auto digit_at = [&](std::size_t i) { return i < t.size() && t[i] >= '0' && t[i] <= '9'; };
    if (t.rfind("0.", 0) == 0 && digit_at(2) && chance(0.5)) t.erase(0, 1);   // ".5"
    if (t.rfind("-0.", 0) == 0 && digit_at(3) && chance(0.5)) t.erase(1, 1);  // "-.5"
    if (t[0] != '-' && chance(0.2)) t.insert(0, 1, '+');
    // Self-check of the generator: the text reads back to exactly x.
    double back = 0;
    const char* first = t.data() + (t[0] == '+' ? 1 : 0);
    const auto [ptr, ec] = std::from_chars(first, t.data() + t.size(), back);
    INFO("generated: ", t);
    REQUIRE(ec == std::errc());
    REQUIRE(ptr == t.data() + t.size());
    REQUIRE(std::bit_cast<std::uint64_t>(back) == std::bit_cast<std::uint64_t>(x));
    return {t, ast::format_real(x)};
  }

  Out text() {
    static const std::vector<string> pieces = {"a", "Z", "0", " ", "'", "\"", "\\", "\n", "\t", "|", "(", ")",
                                               "[", "]", ",", "=", "#", "{}", "\xC3\xA9", "\xE6\xBC\xA2", "~"};
    string s;
    for (std::size_t i = below(9); i > 0; --i) s += pick(pieces);
    const char q = chance(0.5) ? '\'' : '"';
    string t(1, q);
    for (const char c : s) {
      if (c == '\\') t += "\\\\";
      else if (c == q) t += string("\\") + q;
      else if (c == '\n') t += "\\n";
      else if (c == '\t') t += "\\t";
      else if ((c == '\'' || c == '"') && chance(0.5)) t += string("\\") + c;  // an unneeded escape
      else t += c;
    }
    t += q;
    return {t, ast::quote(s)};
  }

  // The canonical text of a default (parsed from its schema text).
  string expand(const ParamSpec& p, const ast::Value& v) const {
    switch (p.type) {
      case Type::integer: return fmt::format("{}", std::get<ast::Number>(v.data).integer);
      case Type::real: return ast::format_real(std::get<ast::Number>(v.data).real);
      case Type::boolean: return std::get<bool>(v.data) ? "true" : "false";
      case Type::string: return ast::quote(std::get<string>(v.data));
      case Type::enumeration:
        if (const auto* s = std::get_if<string>(&v.data)) return *s;
        return std::get<std::shared_ptr<ast::Call>>(v.data)->name;
      case Type::list: {
        ParamSpec element = p;
        element.type = p.element;
        std::vector<string> items;
        for (const auto& item : std::get<std::vector<ast::Value>>(v.data)) items.push_back(expand(element, item));
        return string("[").append(join(items)).append("]");
      }
      case Type::component: {
        const auto& c = *std::get<std::shared_ptr<ast::Call>>(v.data);
        const auto* entry = registry_.find(p.component_kind, c.name);
        REQUIRE(entry);
        const Schema& schema = entry->schema;
        std::vector<string> parts;
        std::vector<string> extras;
        for (std::size_t i = 0; i < schema.params.size(); ++i) {
          const ParamSpec& q = schema.params[i];
          const ast::Value* given = i < c.args.size() && !c.args[i].name ? &c.args[i].value : nullptr;
          for (const auto& a : c.args)
            if (a.name && *a.name == q.name) given = &a.value;
          if (given) parts.push_back(q.name + "=" + expand(q, *given));
          else if (q.default_text) parts.push_back(q.name + "=" + expand(q, ast::parse_value(*q.default_text)));
        }
        for (const auto& a : c.args)
          if (a.name && !schema.find(*a.name))
            parts.push_back(*a.name + "=" + ast::format_real(std::get<ast::Number>(a.value.data).real));
        return parts.empty() ? schema.name : schema.name + "(" + join(parts) + ")";
      }
    }
    return "?";
  }

  // A pipeline: a model, then one to three stages whose needs are met and that keep the
  // structure rules (nothing replaces what an earlier stage provided unless it needs it).
  Out pipeline() {
    Out out = call(Kind::model, 0);
    std::set<string> provided = {"model"};
    for (const auto& p : pick(entries(Kind::model, 0))->schema.provides) (void)p;
    for (std::size_t k = 1 + below(3); k > 0; --k) {
      std::vector<const Registry::Entry*> ready;
      for (const auto* e : entries(Kind::stage, 0)) {
        const auto& needs = e->schema.needs;
        const auto needs_it = [&](const string& n) { return std::find(needs.begin(), needs.end(), n) != needs.end(); };
        const bool met = std::all_of(needs.begin(), needs.end(), [&](const string& n) { return provided.count(n) > 0; });
        const bool replaces = std::any_of(e->schema.provides.begin(), e->schema.provides.end(),
                                          [&](const string& p) { return provided.count(p) > 0 && !needs_it(p); });
        const bool estimates = std::find(e->schema.provides.begin(), e->schema.provides.end(), "estimate") !=
                               e->schema.provides.end();
        const bool ignores = estimates && provided.count("hyperparameters") > 0 && !needs_it("hyperparameters");
        if (met && !replaces && !ignores) ready.push_back(e);
      }
      if (ready.empty()) break;
      const auto* e = pick(ready);
      const Out stage = call(*e, 0);
      out.text += ws() + "|" + ws() + stage.text;
      out.canonical += " | " + stage.canonical;
      provided.insert(e->schema.provides.begin(), e->schema.provides.end());
    }
    out.text = ws() + out.text + ws();
    return out;
  }

  static string join(const std::vector<string>& items) {
    string s;
    for (std::size_t i = 0; i < items.size(); ++i) s += (i ? ", " : "") + items[i];
    return s;
  }

 private:
  const Registry& registry_;
  std::mt19937_64 rng_;
  std::set<string> allowed_;
};

// bind → canonical → bind again: the same text and equal configs.
void round_trip(Registry& registry, Kind kind, const Generator::Out& out) {
  INFO("spec: ", out.text);
  const auto first = registry.bind_text(out.text, kind);
  REQUIRE(first->canonical() == out.canonical);
  const auto second = registry.bind_text(first->canonical(), kind);
  REQUIRE(second->canonical() == first->canonical());
  REQUIRE(*first == *second);
}

TEST_CASE("format_real prints the shortest text that reads back bit-exactly") {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 20000; ++i) {
    const double x = std::bit_cast<double>(rng());
    if (!std::isfinite(x)) continue;
    const string t = ast::format_real(x);
    CAPTURE(t);
    REQUIRE(t.find_first_of(".e") != string::npos);  // never reads back as an integer
    const ast::Value v = ast::parse_value(t);
    const auto& n = number_of(v);
    REQUIRE_FALSE(n.integral);
    REQUIRE(std::bit_cast<std::uint64_t>(n.real) == std::bit_cast<std::uint64_t>(x));
  }
  CHECK(ast::format_real(1.0) == "1.0");
  CHECK(ast::format_real(-0.0) == "-0.0");
  CHECK(ast::format_real(0.1) == "0.1");
}

TEST_CASE("random specs print canonically and bind back to equal configs") {
  Generator gen(reg(), 20240611, good_components);
  const Kind kinds[] = {Kind::kernel, Kind::model, Kind::stage, Kind::optimizer};
  for (int i = 0; i < 3000; ++i) {
    const Kind kind = kinds[gen.below(4)];
    round_trip(reg(), kind, gen.call(kind, 0));
  }
}

TEST_CASE("random pipelines build, print canonically and build back the same") {
  Generator gen(reg(), 99, good_components);
  for (int i = 0; i < 1000; ++i) {
    const auto out = gen.pipeline();
    INFO("spec: ", out.text);
    const auto first = Pipeline::build(out.text, reg());
    REQUIRE(first.canonical() == out.canonical);
    const auto second = Pipeline::build(first.canonical(), reg());
    REQUIRE(second.canonical() == first.canonical());
    REQUIRE(first.elements().size() == second.elements().size());
    for (std::size_t k = 0; k < first.elements().size(); ++k)
      REQUIRE(*first.elements()[k].config == *second.elements()[k].config);
  }
}

TEST_CASE("the real components (tc, fir, ls, ...) round-trip") {
  Registry& real = Registry::instance();
  REQUIRE(real.find(Kind::kernel, "tc"));
  REQUIRE(real.find(Kind::model, "fir"));
  REQUIRE(real.find(Kind::stage, "ls"));
  // Every component alone names every parameter that has a default.
  for (const auto* e : real.entries()) {
    CAPTURE(e->schema.name);
    const bool needs_args = std::any_of(e->schema.params.begin(), e->schema.params.end(),
                                        [](const ParamSpec& p) { return p.required(); });
    if (needs_args) continue;
    const string canonical = real.bind_text(e->schema.name, e->schema.kind)->canonical();
    for (const auto& p : e->schema.params)
      if (p.default_text) CHECK(canonical.find(p.name + "=") != string::npos);
  }
  // Random specs over all of them (binding only: no factory runs).
  Generator gen(real, 5);
  for (const Kind kind : all_kinds) {
    if (!gen.has(kind)) continue;
    for (int i = 0; i < 300; ++i) round_trip(real, kind, gen.call(kind, 0));
  }
  // And whole pipelines of the framework's own plugins.
  for (const char* spec : {"fir | ls", "fir(20, tc, drop) | ls(1e-9)", " fir ( n = 3 ,) |ls ( ) ",
                           "fir(kernel=tc, n=+007) | ls"}) {
    CAPTURE(spec);
    const auto p = Pipeline::build(spec, real);
    const auto q = Pipeline::build(p.canonical(), real);
    CHECK(q.canonical() == p.canonical());
    CHECK(p.canonical().find("fir(n=") == 0);
  }
}

}  // namespace
