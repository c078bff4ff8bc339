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
// burn-in of `burn_in` samples (default 1000), so the test part continues the training part. The truth is g
// of G = k z⁻¹B/A (lags 1..truth_length).
//
// Metrics: `cod` (5.40) — 100 (1 − sqrt(Σ (y − ŷ(t|t−1))² / Σ y²)) over the test rows,
// with the one-step predictor ŷ = W^y y + W^u u of the estimate (its 'stabilize' block
// when there is one, else its w^y, w^u); `dominant_pole` — ρ̄ of the estimate's forward
// model (the 'stabilize' block's, else the result's); `ir_error` — (5.41), the mean of
// sqrt(Σ (g − ĝ)² / Σ g²) over the truth's length and the same for h against the true h =
// C/A; `ir_error_g` the g half alone (any record with a truth); `cod_true` the COD of the
// true model's predictor (Fig. 5.2's reference). The SDK's GeneratedData carries only g: the
// metrics find the system of an armax record from its source ("SPEC record I of N") by
// simulating record I of SPEC again (simulation_of), no SDK change.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <bayesid/registry.hpp>
#include <cstdio>
#include <optional>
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

/// One record with the system of eq. (5.39) behind it: A, B, C in powers of z⁻¹, k, and
/// the true noise impulse response h = C/A (lags 1..truth_length; h(0) = 1).
struct Simulation {
  bayesid::GeneratedData record;
  VectorXd A, B, C, h;
  double k = 0.0;
};

struct Options {
  std::size_t systems = 0;
  std::uint64_t seed = 0;
  Index train = 400, test = 1000, truth_length = 1000, burn_in = 1000;
};

class ArmaxGenerator final : public bayesid::DatasetGenerator {
 public:
  ArmaxGenerator(Options o, std::string spec) : o_(o), spec_(std::move(spec)) {}
  std::size_t count() const override { return o_.systems; }

  bayesid::GeneratedData generate(std::size_t index) const override { return simulate(index).record; }

  /// Record `index` and the system that generated it.
  Simulation simulate(std::size_t index) const {
    if (index >= o_.systems)
      throw std::out_of_range(fmt::format("armax record {} requested, there are {}", index, o_.systems));
    std::seed_seq seq{static_cast<std::uint32_t>(o_.seed), static_cast<std::uint32_t>(o_.seed >> 32),
                      static_cast<std::uint32_t>(index), static_cast<std::uint32_t>(index >> 32)};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> unif(0.0, 1.0);
    std::normal_distribution<double> normal;
    const double pi = std::acos(-1.0);
    Simulation sim;
    sim.A = quadratic(std::polar(0.996, pi / 3), std::polar(0.996, -pi / 3));
    if (unif(rng) < 0.5) {
      const auto r = std::polar(0.9 * unif(rng), pi * unif(rng));
      sim.B = quadratic(r, std::conj(r));
    } else {
      const double s1 = unif(rng) < 0.5 ? -1.0 : 1.0, s2 = unif(rng) < 0.5 ? -1.0 : 1.0;
      sim.B = quadratic(s1 * 0.9 * unif(rng), s2 * 0.9 * unif(rng));
    }
    const auto rc = std::polar(0.65 + 0.08 * unif(rng), pi * unif(rng));
    sim.C = quadratic(rc, std::conj(rc));
    const Index burn = o_.burn_in, N = o_.train + o_.test, total = burn + N;
    VectorXd u(total), e(total);
    for (Index t = 0; t < total; ++t) u(t) = normal(rng);
    for (Index t = 0; t < total; ++t) e(t) = normal(rng);
    VectorXd zB = VectorXd::Zero(4);  // z⁻¹B(z)
    zB.tail(3) = sim.B;
    const VectorXd yu = filter(zB, sim.A, u).tail(N), ye = filter(sim.C, sim.A, e).tail(N);
    sim.k = std::sqrt(sample_variance(ye) / sample_variance(yu));
    bayesid::GeneratedData& out = sim.record;
    out.data.source = fmt::format("{} record {} of {}", spec_, index + 1, o_.systems);
    out.data.input_names = {"u"};
    out.data.output_names = {"y"};
    out.data.u = u.tail(N);
    out.data.y = sim.k * yu + ye;
    VectorXd impulse = VectorXd::Zero(o_.truth_length + 1);
    impulse(0) = 1.0;
    const VectorXd g = sim.k * filter(zB, sim.A, impulse);
    out.truth = g.segment(1, o_.truth_length);
    sim.h = filter(sim.C, sim.A, impulse).segment(1, o_.truth_length);
    return sim;
  }

 private:
  Options o_;
  std::string spec_;
};

// ------------------------------------------------------------------ metrics

/// The system behind a record of this generator, from the record's `source` ("SPEC record
/// I of N", written by simulate): SPEC is bound again (the canonical spec, so every
/// parameter that shaped the record) and record I − 1 simulated again — the SDK's
/// GeneratedData carries only the true g, so this is how the metrics reach the true h and
/// the true predictor. Empty for a record of another source. One cached record per thread
/// (the metrics of one run ask for the same record).
std::optional<Simulation> simulation_of(const bayesid::Dataset& data) {
  thread_local std::string cached_source;
  thread_local std::optional<Simulation> cached;
  if (data.source == cached_source && cached) return cached;
  const std::size_t at = data.source.rfind(" record ");
  if (!data.source.starts_with("armax(") || at == std::string::npos) return std::nullopt;
  std::size_t index = 0, count = 0;
  if (std::sscanf(data.source.c_str() + at, " record %zu of %zu", &index, &count) != 2 || index == 0)
    return std::nullopt;
  try {
    auto& registry = bayesid::Registry::instance();
    const auto generator = registry.create<bayesid::DatasetGenerator>(
        *registry.bind_text(data.source.substr(0, at), bayesid::Kind::dataset));
    const auto* armax = dynamic_cast<const ArmaxGenerator*>(generator.get());
    if (!armax || index > armax->count()) return std::nullopt;
    Simulation sim = armax->simulate(index - 1);
    // The same record, or a record that only shares the name (data edited after generation).
    if (sim.record.data.y.rows() != data.y.rows() || sim.record.data.y != data.y) return std::nullopt;
    cached_source = data.source;
    cached = std::move(sim);
    return cached;
  } catch (const bayesid::Error&) {
    return std::nullopt;
  }
}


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

/// sqrt(Σ (x − x̂)² / Σ x²) over x's length, x̂ extended by zeros.
double relative_error(const VectorXd& truth, const VectorXd& est, const std::string& what, const std::string& source) {
  const Index L = truth.size();
  VectorXd xhat = VectorXd::Zero(L);
  xhat.head(std::min(L, est.size())) = est.head(std::min(L, est.size()));
  const double norm = truth.squaredNorm();
  if (!(norm > 0)) throw bayesid::DataError(fmt::format("ir_error: the true {} is zero", what), source);
  return std::sqrt((truth - xhat).squaredNorm() / norm);
}

bool has_g(const json& e) { return e.contains("g") && e["g"].is_array(); }

/// The g half of (5.41): any record with a true g.
class IrErrorGMetric final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override {
    return in.truth.size() > 0 && in.truth.cols() == 1 && has_g(estimate_of(in.result));
  }
  double score(const bayesid::MetricInput& in) const override {
    return relative_error(in.truth.col(0), to_vector(estimate_of(in.result)["g"]), "impulse response g", in.data.source);
  }
};

/// (5.41): ½ the relative error of g + ½ that of h, on an armax record (the true h).
class IrErrorMetric final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override {
    const json& e = estimate_of(in.result);
    return in.truth.size() > 0 && in.truth.cols() == 1 && has_g(e) && e.contains("h") && e["h"].is_array() &&
           simulation_of(in.data).has_value();
  }
  double score(const bayesid::MetricInput& in) const override {
    const json& e = estimate_of(in.result);
    const std::optional<Simulation> sim = simulation_of(in.data);
    if (!sim) throw bayesid::DataError("ir_error: the record is not an armax record (no true h)", in.data.source);
    return 0.5 * relative_error(in.truth.col(0), to_vector(e["g"]), "impulse response g", in.data.source) +
           0.5 * relative_error(sim->h, to_vector(e["h"]), "noise impulse response h", in.data.source);
  }
};

/// (5.40) of the generating system's own one-step predictor ŷ = y − e, e = (A y − k z⁻¹B u)/C
/// (filtered from rest at the record's first row: the transient decays as the roots of C,
/// |z| ≤ 0.73, long before the test part), the reference of Fig. 5.2.
class CodTrueMetric final : public bayesid::Metric {
 public:
  bool supports(const bayesid::MetricInput& in) const override {
    return in.validate_from > 0 && in.data.inputs() == 1 && simulation_of(in.data).has_value();
  }
  double score(const bayesid::MetricInput& in) const override {
    const std::optional<Simulation> sim = simulation_of(in.data);
    if (!sim) throw bayesid::DataError("cod_true: the record is not an armax record", in.data.source);
    const VectorXd y = in.data.y.col(0), u = in.data.u.col(0);
    VectorXd zB = VectorXd::Zero(4);
    zB.tail(3) = sim->k * sim->B;
    const VectorXd e = filter(sim->A, sim->C, y) - filter(zB, sim->C, u);
    double num = 0, den = 0;
    for (Index t = in.validate_from; t < y.size(); ++t) {
      num += e(t) * e(t);
      den += y(t) * y(t);
    }
    if (!(den > 0)) throw bayesid::DataError("cod_true: the test output is zero", in.data.source);
    return 100.0 * (1.0 - std::sqrt(num / den));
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
  schema.add(param::integer("burn_in",
                            "samples simulated (from rest) and dropped before the record; 0: the record starts "
                            "from rest, with the transient of the 0.996 pair in its training part")
                 .def(1000)
                 .in(Range::closed(0, 1e7)));
  schema.add(param::integer("seed", "seed; record i depends on (seed, i) only").def(1).in(Range::closed(0, 9.007e15)));
  registry.add<DatasetGenerator>(schema, [](const Config& c) -> std::unique_ptr<DatasetGenerator> {
    Options o;
    o.systems = static_cast<std::size_t>(c.integer("systems"));
    o.seed = static_cast<std::uint64_t>(c.integer("seed"));
    o.train = c.integer("N");
    o.test = c.integer("test");
    o.truth_length = c.integer("truth_length");
    o.burn_in = c.integer("burn_in");
    // As bank's: all of it is written (simulate) or fitted (studies), so bound the total before
    // a typo starts a run of days or terabytes.
    constexpr double max_values = 1e9;
    const double total = static_cast<double>(o.systems) * static_cast<double>(o.train + o.test + o.truth_length);
    if (total > max_values)
      c.fail("systems", fmt::format("systems={} × (N={} + test={} + truth_length={}) = {:.3g} samples, more than the "
                                    "{:.0e} an armax bank may hold (about 40 bytes of CSV each); use fewer systems or "
                                    "shorter records",
                                    o.systems, o.train, o.test, o.truth_length, total, max_values));
    return std::make_unique<ArmaxGenerator>(o, c.canonical());
  });
  add_metric<CodMetric>(registry, "cod", "one-step coefficient of determination on the test part, eq. (5.40), in %",
                        "100 (1 − sqrt(Σ (y − ŷ(t|t−1))² / Σ y²)) over the held-out rows (--split), with the ARX "
                        "predictor of the estimate (its 'stabilize' block when present). Single input.");
  add_metric<DominantPoleMetric>(registry, "dominant_pole", "dominant pole modulus ρ̄ of the forward model",
                                 "max |roots of A(z)| of the estimate's forward model (the 'stabilize' block's when "
                                 "present; for the MCMC mean the largest over its draws).");
  add_metric<IrErrorMetric>(registry, "ir_error", "impulse-response error of the forward model, eq. (5.41)",
                            "½ sqrt(Σ (g − ĝ)² / Σ g²) + ½ sqrt(Σ (h − ĥ)² / Σ h²) over the truth's length (lags "
                            "1..truth_length; ĝ, ĥ extended by zeros; the 'stabilize' block's g, h when present). "
                            "Needs an armax record (the true h is found from the record's source); single input.");
  add_metric<IrErrorGMetric>(registry, "ir_error_g", "relative impulse-response error of g, the g half of eq. (5.41)",
                             "sqrt(Σ (g − ĝ)² / Σ g²) over the truth's length (ĝ extended by zeros; the 'stabilize' "
                             "block's g when present). Any record with a truth; single input.");
  add_metric<CodTrueMetric>(registry, "cod_true",
                            "the COD (5.40) of the true ARMAX model's one-step predictor on the test part",
                            "100 (1 − sqrt(Σ e² / Σ y²)) over the held-out rows, e = (A y − k z⁻¹B u)/C the "
                            "innovation of the system (5.39) that generated the armax record (the reference of Fig. "
                            "5.2; independent of the estimate). Needs an armax record and --split.");
}

}  // namespace

BAYESID_PLUGIN("armax", "0.1.0", register_components)
