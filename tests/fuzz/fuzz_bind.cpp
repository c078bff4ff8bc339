// libFuzzer harness for the binder and canonical printing (framework/src/bind.cpp,
// config.cpp) against a small registry with a component of every parameter type.
//
// Any input either binds or throws a SpecError about the input itself (right spec,
// position inside it, a three-line report); a config that binds prints a canonical
// spec that binds again to an equal config and prints identically.
#include <bayesid/config.hpp>
#include <bayesid/error.hpp>
#include <bayesid/registry.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <string_view>

namespace {

using namespace bayesid;

[[noreturn]] void bug(const char* what, const std::string& detail = {}) {
  std::fprintf(stderr, "fuzz_bind: invariant broken: %s\n%s\n", what, detail.c_str());
  std::abort();
}

class NullKernel final : public Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override { return {}; }
  void matrix(Eigen::Index, const Eigen::VectorXd&, Eigen::MatrixXd&) const override {}
  void gradient(Eigen::Index, const Eigen::VectorXd&, std::vector<Eigen::MatrixXd>&) const override {}
};

Registry& registry() {
  static Registry* r = [] {
    auto* reg = new Registry();
    using namespace param;
    const auto kernel = [](const Config&) -> std::unique_ptr<Kernel> { return std::make_unique<NullKernel>(); };
    const auto none_model = [](const Config&) -> std::unique_ptr<Model> { return nullptr; };
    const auto none_stage = [](const Config&) -> std::unique_ptr<Stage> { return nullptr; };
    const auto none_opt = [](const Config&) -> std::unique_ptr<Optimizer> { return nullptr; };
    reg->add<Kernel>(Schema(Kind::kernel, "tc", "t"), kernel);
    reg->add<Kernel>(Schema(Kind::kernel, "sk", "t")
                         .add(real("scale", "d").def(1.0).in(Range::above(0)))
                         .add(boolean("flag", "d").def(false)),
                     kernel);
    reg->add<Kernel>(Schema(Kind::kernel, "sum", "t")
                         .add(component_list("parts", Kind::kernel, "d").in(Range::closed(1, 3)))
                         .add(list("w", Type::real, "d").in(Range::closed(0, 3)).opt()),
                     kernel);
    reg->add<Kernel>(Schema(Kind::kernel, "cyc", "t").add(component("inner", Kind::kernel, "d").def_spec("cyc")), kernel);
    ParamSpec modes = list("modes", Type::enumeration, "d").opt();
    modes.choices = {"a", "b", "c.d"};
    reg->add<Model>(Schema(Kind::model, "mdl", "t")
                        .add(integer("n", "d").def(10).in(Range::closed(1, 1000)))
                        .add(component("kernel", Kind::kernel, "d").def_spec("sk"))
                        .add(enumeration("mode", {"fast", "exact"}, "d").def_spec("fast"))
                        .add(string("label", "d").def_spec("'x'"))
                        .add(real("tol", "d").def(0.5).in(Range{0.0, 1.0, true, false}))
                        .add(list("gains", Type::real, "d").def_spec("[]").in(Range::closed(0, 3)))
                        .add(modes)
                        .provide("model"),
                    none_model);
    reg->add<Model>(Schema(Kind::model, "mm", "t").add(integer("order", "d")).add(string("note", "d").opt()), none_model);
    reg->add<Stage>(Schema(Kind::stage, "fx", "t").add(real("scale", "d").def(1.0)).accept_open_reals(), none_stage);
    reg->add<Stage>(Schema(Kind::stage, "st", "t")
                        .add(component("optimizer", Kind::optimizer, "d").def_spec("opt(3)"))
                        .add(component_list("kernels", Kind::kernel, "d").def_spec("[tc, sk(2)]")),
                    none_stage);
    reg->add<Optimizer>(Schema(Kind::optimizer, "opt", "t").add(integer("maxit", "d").def(50).min(1)), none_opt);
    return reg;
  }();
  return *r;
}

void check_error(const SpecError& e, std::string_view input) {
  if (input.size() <= 64 * 1024 && e.spec() != input) bug("a SpecError about another text", e.report());
  if (e.position() > e.spec().size()) bug("error position past the end", e.report());
  std::size_t lines = 0;
  for (char c : e.report()) lines += c == '\n';
  if (lines != 2) bug("the report is not three lines", e.report());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  for (const Kind kind : {Kind::kernel, Kind::model, Kind::stage}) {
    std::shared_ptr<const Config> first;
    try {
      first = registry().bind_text(input, kind);
    } catch (const SpecError& e) {
      check_error(e, input);
      continue;
    }
    const std::string canonical = first->canonical();
    std::shared_ptr<const Config> second;
    try {
      second = registry().bind_text(canonical, kind);
    } catch (const SpecError& e) {
      bug("the canonical spec does not bind", std::string(input) + "\n" + e.report());
    }
    if (second->canonical() != canonical) bug("the canonical spec prints differently", canonical);
    if (!(*second == *first)) bug("the canonical spec binds to another config", canonical);
  }
  return 0;
}
