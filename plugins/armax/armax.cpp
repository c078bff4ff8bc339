// armax — the data of thesis §5.6 and the three scores of its Figs 5.2–5.4.
//
// Generator `armax(systems, seed, N, test, truth_length)`: record i is a second-order
// SISO ARMAX system (eq. 5.39)
//     A(z) y(t) = k z⁻¹ B(z) u(t) + C(z) e(t),
// A monic with the roots 0.996·e^{±jπ/3} (a marginally stable pair), B(z) = 1 + b₁z⁻¹ + b₂z⁻²
// with roots of modulus uniform on [0, 0.9) (a complex pair or two real roots, probability
// ½ each), C(z) monic with a complex pair of roots of modulus uniform on [0.65, 0.73] and
// argument uniform on (0, π) (so the predictor, 1 − 1/H = 1 − A/C, decays within ~30 lags).
// u and e are independent white N(0, 1); k = sqrt(var(y_e)/var(y_u)) with y_u = B/A u and
// y_e = C/A e (sample variances over the record), so the SNR is 1. Rows 1..N are the
// training part and N+1..N+test the test part (use `bayesid study --split N/(N+test)`,
// e.g. 0.28572 for 400 + 1000). The signals are simulated from a state reached after a
// burn-in of 1000 samples, so the test part continues the training part. The truth is g
// of G = k z⁻¹B/A (lags 1..truth_length).
//
// Metrics: `cod` (5.40) — 100 (1 − sqrt(Σ (y − ŷ(t|t−1))² / Σ y²)) over the test rows,
// with the one-step predictor ŷ = W^y y + W^u u of the estimate (its 'stabilize' block
// when there is one, else its w^y, w^u); `dominant_pole` — ρ̄ of the estimate's forward
// model (the 'stabilize' block's, else the result's); `ir_error` — the g half of (5.41),
// sqrt(Σ (g − ĝ)² / Σ g²) over the truth's length (the h half needs the true h, which a
// generated record does not carry to metrics: the SDK's GeneratedData has only g).
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>
#include <complex>
#include <random>

namespace {

using Eigen::Index;
using Eigen::VectorXd;
using json = nlohmann::json;

/// y = (num/den) x, num and den in powers of z⁻¹ (den(0) = 1), zero initial state.
VectorXd filter(const VectorXd& num, const VectorXd& den, const VectorXd& x) {
  VectorXd y = VectorXd::Zero(x.size());
  for (Index t = 0; t < x.size(); ++t) {
    double acc = 0;
    for (Index k = 0; k < num.size() && k <= t; ++k) acc += num(k) * x(t - k);
    for (Index k = 1; k < den.size() && k <= t; ++k) acc -= den(k) * y(t - k);
    y(t) = acc;
  }
  return y;
}

double sample_variance(const VectorXd& x) {
  const double m = x.mean();
  return (x.array() - m).square().sum() / static_cast<double>(x.size() - 1);
}

/// (1 − r₁z⁻¹)(1 − r₂z⁻¹) for a conjugate pair or two real roots.
VectorXd quadratic(std::complex<double> r1, std::complex<double> r2) {
  VectorXd p(3);
  p << 1.0, -(r1 + r2).real(), (r1 * r2).real();
  return p;
}

struct Options {
  std::size_t systems = 0;
  std::uint64_t seed = 0;
  Index train = 400, test = 1000, truth_length = 1000;
};

class ArmaxGenerator final : public bayesid::DatasetGenerator {
 public:
  ArmaxGenerator(Options o, std::string spec) : o_(o), spec_(std::move(spec)) {}
  std::size_t count() const override { return o_.systems; }

  bayesid::GeneratedData generate(std::size_t index) const override {
    if (index >= o_.systems)
      throw std::out_of_range(fmt::format("armax record {} requested, there are {}", index, o_.systems));
    std::seed_seq seq{static_cast<std::uint32_t>(o_.seed), static_cast<std::uint32_t>(o_.seed >> 32),
                      static_cast<std::uint32_t>(index), static_cast<std::uint32_t>(index >> 32)};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> unif(0.0, 1.0);
    std::normal_distribution<double> normal;
    const double pi = std::acos(-1.0);
    const VectorXd A = quadratic(std::polar(0.996, pi / 3), std::polar(0.996, -pi / 3));
    VectorXd B;
    if (unif(rng) < 0.5) {
      const auto r = std::polar(0.9 * unif(rng), pi * unif(rng));
      B = quadratic(r, std::conj(r));
    } else {
      const double s1 = unif(rng) < 0.5 ? -1.0 : 1.0, s2 = unif(rng) < 0.5 ? -1.0 : 1.0;
      B = quadratic(s1 * 0.9 * unif(rng), s2 * 0.9 * unif(rng));
    }
    const auto rc = std::polar(0.65 + 0.08 * unif(rng), pi * unif(rng));
    const VectorXd C = quadratic(rc, std::conj(rc));
    const Index burn = 1000, N = o_.train + o_.test, total = burn + N;
    VectorXd u(total), e(total);
    for (Index t = 0; t < total; ++t) u(t) = normal(rng);
    for (Index t = 0; t < total; ++t) e(t) = normal(rng);
    VectorXd zB = VectorXd::Zero(4);  // z⁻¹B(z)
    zB.tail(3) = B;
    const VectorXd yu = filter(zB, A, u).tail(N), ye = filter(C, A, e).tail(N);
    const double k = std::sqrt(sample_variance(ye) / sample_variance(yu));
    bayesid::GeneratedData out;
    out.data.source = fmt::format("{} record {} of {}", spec_, index + 1, o_.systems);
    out.data.input_names = {"u"};
    out.data.output_names = {"y"};
    out.data.u = u.tail(N);
    out.data.y = k * yu + ye;
    VectorXd impulse = VectorXd::Zero(o_.truth_length + 1);
    impulse(0) = 1.0;
    const VectorXd g = k * filter(zB, A, impulse);
    out.truth = g.segment(1, o_.truth_length);
    return out;
  }

 private:
  Options o_;
  std::string spec_;
};

// ------------------------------------------------------------------ metrics

VectorXd to_vector(const json& j) {
  const auto v = j.get<std::vector<double>>();
  return Eigen::Map<const VectorXd>(v.data(), static_cast<Index>(v.size()));
}

/// The object that describes the final estimate's forward model: the stabilize block when
/// there is one, else the result itself.
const json& estimate_of(const json& result) { return result.contains("stabilize") ? result["stabilize"] : result; }

class CodMetric final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override {
    const json& e = estimate_of(in.result);
    return in.validate_from > 0 && e.contains("wy") && e.contains("wu") && e["wu"].is_array() && in.data.inputs() == 1;
  }
  double score(const bayesid::MetricInput& in) const override {
    const json& e = estimate_of(in.result);
    const VectorXd wy = to_vector(e["wy"]), wu = to_vector(e["wu"]);
    const VectorXd y = in.data.y.col(0), u = in.data.u.col(0);
    double num = 0, den = 0;
    for (Index t = in.validate_from; t < y.size(); ++t) {
      double p = 0;
      for (Index k = 1; k <= wy.size() && k <= t; ++k) p += wy(k - 1) * y(t - k);
      for (Index k = 1; k <= wu.size() && k <= t; ++k) p += wu(k - 1) * u(t - k);
      num += (y(t) - p) * (y(t) - p);
      den += y(t) * y(t);
    }
    if (!(den > 0)) throw bayesid::DataError("cod: the test output is zero", in.data.source);
    return 100.0 * (1.0 - std::sqrt(num / den));
  }
};

class DominantPoleMetric final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override { return estimate_of(in.result).contains("dominant_pole"); }
  double score(const bayesid::MetricInput& in) const override {
    return estimate_of(in.result)["dominant_pole"].get<double>();
  }
};

class IrErrorMetric final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override {
    return in.truth.size() > 0 && in.truth.cols() == 1 && estimate_of(in.result).contains("g") &&
           estimate_of(in.result)["g"].is_array();
  }
  double score(const bayesid::MetricInput& in) const override {
    const VectorXd est = to_vector(estimate_of(in.result)["g"]);
    const Index L = in.truth.rows();
    VectorXd ghat = VectorXd::Zero(L);
    ghat.head(std::min(L, est.size())) = est.head(std::min(L, est.size()));
    const double norm = in.truth.col(0).squaredNorm();
    if (!(norm > 0)) throw bayesid::DataError("ir_error: the true impulse response is zero", in.data.source);
    return std::sqrt((in.truth.col(0) - ghat).squaredNorm() / norm);
  }
};

template <class M>
void add_metric(bayesid::Registry& registry, const char* name, const char* summary, const char* doc) {
  bayesid::Schema schema(bayesid::Kind::metric, name, summary);
  schema.describe(doc);
  registry.add<bayesid::Metric>(schema, [](const bayesid::Config&) -> std::unique_ptr<bayesid::Metric> {
    return std::make_unique<M>();
  });
}

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::dataset, "armax",
                "second-order ARMAX systems with a marginally stable pair of poles (thesis eq. 5.39, §5.6)");
  schema.describe(
      "Record i depends on (seed, i) only. A(z) has the roots 0.996·e^{±jπ/3}; B(z) monic of degree 2 with roots "
      "of modulus below 0.9; C(z) monic with a complex pair of modulus in [0.65, 0.73]; u, e white N(0, 1); k "
      "sets the SNR var(k y_u)/var(y_e) to 1 (eq. 5.39). Rows 1..N are the training part, the next `test` rows "
      "the test part (bayesid study --split N/(N+test)); truth g(1..truth_length) of k z⁻¹B/A.");
  schema.add(param::integer("systems", "number of systems (records)").def(20).in(Range::closed(1, 1e9)));
  schema.add(param::integer("N", "training samples").def(400).in(Range::closed(10, 1e7)));
  schema.add(param::integer("test", "test samples after the training part").def(1000).in(Range::closed(1, 1e7)));
  schema.add(param::integer("truth_length", "length of the true impulse response g").def(1000).in(
      Range::closed(1, 1e6)));
  schema.add(param::integer("seed", "seed; record i depends on (seed, i) only").def(1).in(Range::closed(0, 9.007e15)));
  registry.add<DatasetGenerator>(schema, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    Options o;
    o.systems = static_cast<std::size_t>(c.integer("systems"));
    o.seed = static_cast<std::uint64_t>(c.integer("seed"));
    o.train = c.integer("N");
    o.test = c.integer("test");
    o.truth_length = c.integer("truth_length");
    return std::make_unique<ArmaxGenerator>(o, c.canonical());
  });
  add_metric<CodMetric>(registry, "cod", "one-step coefficient of determination on the test part, eq. (5.40), in %",
                        "100 (1 − sqrt(Σ (y − ŷ(t|t−1))² / Σ y²)) over the held-out rows (--split), with the ARX "
                        "predictor of the estimate (its 'stabilize' block when present). Single input.");
  add_metric<DominantPoleMetric>(registry, "dominant_pole", "dominant pole modulus ρ̄ of the forward model",
                                 "max |roots of A(z)| of the estimate's forward model (the 'stabilize' block's when "
                                 "present; for the MCMC mean the largest over its draws).");
  add_metric<IrErrorMetric>(registry, "ir_error", "relative impulse-response error of g, the g half of eq. (5.41)",
                            "sqrt(Σ (g − ĝ)² / Σ g²) over the truth's length (ĝ extended by zeros; the 'stabilize' "
                            "block's g when present). Needs a truth; single input.");
}

}  // namespace

BAYESID_PLUGIN("armax", "0.1.0", register_components)
