// template_first_order — an out-of-tree bayesid dataset plugin, written as a template to copy.
//
// A bank of first-order systems y(t) = a·y(t−1) + b·u(t−1) + e(t): record i has its own
// pole a ∈ [a_min, a_max], gain b = 1 − a (unit DC gain), white Gaussian input and noise
// of standard deviation `noise`. Its true impulse response g(k) = b·a^(k−1) comes with
// it. Record i is drawn from an engine seeded with (seed, i) alone, so any record can be
// regenerated without the others — what `bayesid check dataset` verifies — and
// `bayesid simulate --spec "template_first_order(records=5)" --out DIR` writes them.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>
#include <random>

namespace {

using Eigen::Index;

class FirstOrderBank final : public bayesid::DatasetGenerator {
 public:
  FirstOrderBank(std::size_t records, Index samples, double a_min, double a_max, double noise, std::uint64_t seed)
      : records_(records), samples_(samples), a_min_(a_min), a_max_(a_max), noise_(noise), seed_(seed) {}

  std::size_t count() const override { return records_; }

  bayesid::GeneratedData generate(std::size_t index) const override {
    if (index >= records_) throw std::out_of_range(fmt::format("record {} of {}", index, records_));
    std::seed_seq seq{static_cast<std::uint32_t>(seed_), static_cast<std::uint32_t>(seed_ >> 32),
                      static_cast<std::uint32_t>(index), static_cast<std::uint32_t>(index >> 32)};
    std::mt19937_64 rng(seq);
    std::normal_distribution<double> normal;
    const double a = std::uniform_real_distribution<double>(a_min_, a_max_)(rng), b = 1.0 - a;

    bayesid::GeneratedData out;
    out.data.source = fmt::format("template_first_order record {} (a = {:.4f})", index, a);
    out.data.input_names = {"u"};
    out.data.output_names = {"y"};
    out.data.u.resize(samples_, 1);
    out.data.y.resize(samples_, 1);
    double y_prev = 0.0, u_prev = 0.0;
    for (Index t = 0; t < samples_; ++t) {
      const double x = a * y_prev + b * u_prev;  // noise-free output
      out.data.u(t, 0) = normal(rng);
      out.data.y(t, 0) = x + noise_ * normal(rng);
      y_prev = x;
      u_prev = out.data.u(t, 0);
    }
    out.truth.resize(100, 1);
    for (Index k = 1; k <= 100; ++k) out.truth(k - 1, 0) = b * std::pow(a, static_cast<double>(k - 1));
    return out;
  }

 private:
  std::size_t records_;
  Index samples_;
  double a_min_, a_max_, noise_;
  std::uint64_t seed_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::dataset, "template_first_order", "first-order systems with unit DC gain (dataset template)");
  schema.describe("Record i: y(t) = a y(t−1) + (1−a) u(t−1) + e(t), a uniform in [a_min, a_max], u and e white "
                  "Gaussian; truth g(k) = (1−a) a^(k−1), k = 1..100. Built out of tree from bayesid's "
                  "examples/plugin-templates/dataset.");
  schema.add(param::integer("records", "number of records").def(10).in(Range::closed(1, 1000000)));
  schema.add(param::integer("N", "samples per record").def(500).in(Range::closed(2, 100000000)));
  schema.add(param::real("a_min", "smallest pole").def(0.5).in(Range::closed(-0.999, 0.999)));
  schema.add(param::real("a_max", "largest pole").def(0.95).in(Range::closed(-0.999, 0.999)));
  schema.add(param::real("noise", "noise standard deviation").def(0.1).in(Range::at_least(0.0)));
  schema.add(param::integer("seed", "seed of the bank (record i uses seed and i alone)").def(1).in(Range::at_least(0)));
  registry.add<DatasetGenerator>(schema, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    if (c.real("a_min") > c.real("a_max"))
      c.fail("a_min", fmt::format("a_min = {} must not exceed a_max = {}", c.real("a_min"), c.real("a_max")));
    return std::make_unique<FirstOrderBank>(static_cast<std::size_t>(c.integer("records")), c.integer("N"),
                                            c.real("a_min"), c.real("a_max"), c.real("noise"),
                                            static_cast<std::uint64_t>(c.integer("seed")));
  });
}

}  // namespace

BAYESID_PLUGIN("template_first_order", "0.1.0", register_components)
