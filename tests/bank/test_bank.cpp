// Tests of the `bank` dataset generator (plugins/bank): the plugin is loaded through the
// registry; its system-drawing code (plugins/bank/system.cpp) is compiled into this test
// too, so that the poles and the realisation, which GeneratedData does not carry, can be
// checked, and the plugin's records are checked to be exactly those draws.
#include <bayesid/dataset.hpp>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/registry.hpp>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstring>
#include <limits>
#include <numeric>
#include <numbers>
#include <set>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "../../plugins/bank/system.hpp"
#include "support.hpp"

namespace {

using bayesid::DatasetGenerator;
using bayesid::GeneratedData;
using bayesid::Kind;
using bayesid::Registry;
using Eigen::Index;
namespace bank = bayesid::bank;

std::shared_ptr<DatasetGenerator> make(const std::string& spec) {
  auto& registry = Registry::instance();
  const auto config = registry.bind_text(spec, Kind::dataset);
  return registry.create<DatasetGenerator>(*config);
}

bool identical(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && (a.array() == b.array()).all();
}

// Periodogram P(k) = |Σ_t x(t) e^{−2πikt/N}|² / N, k = 0..N/2, by the naive DFT over a table of the N roots
// of unity (no FFT code shared with the generator).
std::vector<double> periodogram(const Eigen::VectorXd& x) {
  const Index N = x.size();
  std::vector<std::complex<double>> root(static_cast<std::size_t>(N));
  for (Index m = 0; m < N; ++m) {
    const long double angle = -2.0L * std::numbers::pi_v<long double> * static_cast<long double>(m) / static_cast<long double>(N);
    root[static_cast<std::size_t>(m)] = {static_cast<double>(std::cos(angle)), static_cast<double>(std::sin(angle))};
  }
  std::vector<double> P(static_cast<std::size_t>(N / 2 + 1));
  for (Index k = 0; k <= N / 2; ++k) {
    std::complex<double> sum = 0.0;
    for (Index t = 0; t < N; ++t) sum += x(t) * root[static_cast<std::size_t>((k * t) % N)];
    P[static_cast<std::size_t>(k)] = std::norm(sum) / static_cast<double>(N);
  }
  return P;
}

// The impulse response of the system's transfer function, independently of its simulation:
// each modal block is turned into B_i(q⁻¹)/A_i(q⁻¹) by hand, the blocks are summed over a
// common denominator in long double, and g(k) follows by long division of B by A.
//   real mode p, b, c:      c b q⁻¹ / (1 − p q⁻¹)
//   pair block [[a,w],[−w,a]]: c^T (zI − A)⁻¹ b = ((z − a)(c1b1 + c2b2) + w(c1b2 − c2b1)) / ((z − a)² + w²)
std::vector<long double> long_division(const bank::System& s, Index length) {
  using Poly = std::vector<long double>;
  auto mul = [](const Poly& x, const Poly& y) {
    Poly z(x.size() + y.size() - 1, 0.0L);
    for (std::size_t i = 0; i < x.size(); ++i)
      for (std::size_t j = 0; j < y.size(); ++j) z[i + j] += x[i] * y[j];
    return z;
  };
  auto add = [](Poly x, const Poly& y) {
    if (y.size() > x.size()) x.resize(y.size(), 0.0L);
    for (std::size_t i = 0; i < y.size(); ++i) x[i] += y[i];
    return x;
  };
  std::vector<Poly> nums, dens;
  for (const auto& m : s.reals) {
    nums.push_back({0.0L, static_cast<long double>(m.c) * m.b});
    dens.push_back({1.0L, -static_cast<long double>(m.p)});
  }
  for (const auto& m : s.pairs) {
    const long double a = m.a, w = m.w;
    const long double alpha = static_cast<long double>(m.c1) * m.b1 + static_cast<long double>(m.c2) * m.b2;
    const long double beta = static_cast<long double>(m.c1) * m.b2 - static_cast<long double>(m.c2) * m.b1;
    nums.push_back({0.0L, alpha, w * beta - a * alpha});
    dens.push_back({1.0L, -2.0L * a, a * a + w * w});
  }
  Poly A{1.0L}, B{0.0L};
  for (std::size_t i = 0; i < nums.size(); ++i) {
    Poly term = nums[i];
    for (std::size_t j = 0; j < dens.size(); ++j)
      if (j != i) term = mul(term, dens[j]);
    B = add(B, term);
    A = mul(A, dens[i]);
  }
  std::vector<long double> g(static_cast<std::size_t>(length + 1), 0.0L);
  for (std::size_t k = 0; k < g.size(); ++k) {
    long double v = k < B.size() ? B[k] : 0.0L;
    for (std::size_t j = 1; j < A.size() && j <= k; ++j) v -= A[j] * g[k - j];
    g[k] = v;
  }
  return g;  // g[0] is the direct term
}

// Options equal to what the plugin binds for these values (used to rebuild its draws).
bank::Options options(Index samples, int order, double radius, std::uint64_t seed, Index truth_length = 100,
                      bank::Method method = bank::Method::ct) {
  bank::Options o;
  o.method = method;
  o.samples = samples;
  o.order = order;
  o.radius = radius;
  o.seed = seed;
  o.truth_length = truth_length;
  return o;
}

// Σ_{k>L} |g(k)| ≤ Σ_i |r_i| |p_i|^L / (1 − |p_i|), from g(k) = Σ_i r_i p_i^{k−1}.
double tail_bound(const bank::System& s, Index L) {
  const auto p = s.poles();
  const auto r = s.residues();
  double sum = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i)
    sum += std::abs(r[i]) * std::pow(std::abs(p[i]), static_cast<double>(L)) / (1.0 - std::abs(p[i]));
  return sum;
}

// Expect a SpecError whose caret starts at `value` in the spec (after its first occurrence of `at`).
void expect_caret(const std::string& spec, const std::string& at, const std::string& value) {
  CAPTURE(spec);
  const std::size_t expected = spec.find(at) + at.size();
  REQUIRE(spec.find(at) != std::string::npos);
  try {
    (void)make(spec);
    FAIL("no error for " << spec);
  } catch (const bayesid::SpecError& e) {
    CAPTURE(e.report());
    CHECK(e.position() == expected);
    CHECK(e.length() >= 1);
    CHECK(spec.compare(e.position(), value.size(), value) == 0);
  }
}

}  // namespace

TEST_CASE("bank is registered with the D4 defaults and a documented schema") {
  auto& registry = Registry::instance();
  const auto* entry = registry.find(Kind::dataset, "bank");
  REQUIRE(entry != nullptr);
  CHECK(!entry->schema.summary.empty());
  CHECK(!entry->schema.doc.empty());
  for (const auto& p : entry->schema.params) CHECK(!p.doc.empty());
  const auto c = registry.bind_text("bank", Kind::dataset);
  CHECK(c->integer("systems") == 20);
  CHECK(c->integer("N") == 500);
  CHECK(c->integer("order") == 30);
  CHECK(!c->has("min_order"));
  CHECK(c->real("radius") == 0.95);
  CHECK(c->real("band") == 0.8);
  CHECK(c->real("snr") == 1.0);
  CHECK(c->string("input") == "rgs");
  CHECK(c->integer("truth_length") == 100);
  CHECK(c->string("method") == "ct");
  CHECK(c->string("sampling") == "matlab");
  const auto g = registry.create<DatasetGenerator>(*c);
  CHECK(g->count() == 20);
  const GeneratedData d = g->generate(0);
  CHECK(d.data.samples() == 500);
  CHECK(d.data.inputs() == 1);
  CHECK(d.data.outputs() == 1);
  CHECK(d.data.input_names == std::vector<std::string>{"u"});
  CHECK(d.data.output_names == std::vector<std::string>{"y"});
  CHECK(d.truth.rows() == 100);
  CHECK(d.truth.cols() == 1);
  CHECK(d.data.source.find(c->canonical()) == 0);
  CHECK(d.data.source.find("record 1 of 20") != std::string::npos);
  CHECK(d.data.u.allFinite());
  CHECK(d.data.y.allFinite());
  CHECK_THROWS_AS((void)g->generate(20), std::out_of_range);
}

TEST_CASE("the plugin's records are exactly the documented draws") {
  bank::Options ct = options(300, 12, 0.95, 42, 50);
  bank::Options nominal = options(300, 12, 0.9, 42, 50);
  nominal.sampling = bank::Sampling::nominal;
  const bank::Options dt = options(300, 12, 0.9, 42, 50, bank::Method::dt);
  const std::string common = "systems=4, N=300, order=12, snr=2, truth_length=50, seed=42";
  for (const auto& [spec, base] : std::vector<std::pair<std::string, bank::Options>>{
           {"bank(" + common + ")", ct},
           {"bank(" + common + ", radius=0.9, sampling=nominal)", nominal},
           {"bank(" + common + ", radius=0.9, method=dt)", dt}}) {
    CAPTURE(spec);
    const auto g = make(spec);
    bank::Options o = base;
    o.snr = 2.0;
    for (std::size_t i = 0; i < 4; ++i) {
      const auto d = g->generate(i);
      const auto r = bank::draw_record(o, i);
      CHECK(identical(d.data.u, r.u));
      CHECK(identical(d.data.y, r.y));
      CHECK(identical(d.truth, r.g));
      CHECK(identical(r.y, r.y0 + r.e));
    }
  }
}

TEST_CASE("method=dt: every pole lies strictly inside the radius, min_radius and the order range are honoured") {
  struct Case {
    bank::Options o;
    int records;
  };
  std::vector<Case> cases;
  cases.push_back({options(50, 30, 0.95, 1, 100, bank::Method::dt), 40});  // D4
  bank::Options annulus = options(50, 20, 0.5, 2, 100, bank::Method::dt);
  annulus.min_radius = 0.4;
  annulus.min_order = 3;
  cases.push_back({annulus, 60});
  cases.push_back({options(50, 40, 1.0 - 1e-15, 3, 100, bank::Method::dt), 20});  // moduli may round up to the radius
  for (const auto& c : cases) {
    const bank::Options& o = c.o;
    const int records = c.records;
    CAPTURE(o.radius);
    std::set<int> orders;
    double modulus_sum = 0.0;
    int poles_seen = 0;
    for (int i = 0; i < records; ++i) {
      bank::Random rng(o.seed, static_cast<std::uint64_t>(i), bank::Stream::system);
      const bank::System s = bank::draw_system(o, rng);
      const auto p = s.poles();
      REQUIRE(static_cast<int>(p.size()) == s.order());
      if (o.min_order) {
        CHECK(s.order() >= *o.min_order);
        CHECK(s.order() <= o.order);
      } else {
        CHECK(s.order() == o.order);
      }
      orders.insert(s.order());
      for (const auto& z : p) {
        CHECK(std::abs(z) < o.radius);
        CHECK(std::abs(z) >= o.min_radius * (1 - 1e-15));
        modulus_sum += std::abs(z);
        ++poles_seen;
      }
      // conjugate pairs have a nonzero imaginary part of opposite signs; real poles are real
      for (const auto& m : s.pairs) CHECK(m.w >= 0.0);
      // unit H2 norm
      CHECK(s.h2_squared() == doctest::Approx(1.0).epsilon(1e-12));
    }
    if (o.min_order) {
      // 60 draws from 18 equally likely orders: each of the extremes is missed with probability (17/18)^60 ≈ 3%;
      // check the spread instead: at least half of the orders appear.
      CHECK(orders.size() >= 9);
    }
    // Moduli are uniform on [min_radius, radius): mean (r0 + r1)/2, sd (r1 − r0)/√12 per pole. The poles of a pair
    // share a modulus, so count the effective sample as half the poles: 5 sd of that mean.
    const double mean = modulus_sum / poles_seen;
    const double sd = (o.radius - o.min_radius) / std::sqrt(12.0) / std::sqrt(poles_seen / 2.0);
    CHECK(std::abs(mean - (o.radius + o.min_radius) / 2) < 5 * sd);
  }
}

TEST_CASE("the truth is the transfer function's impulse response (long division in long double)") {
  // Modest systems: order 10, radius 0.6, where the direct-form recursion in long double is accurate.
  bank::Options nominal = options(100, 10, 0.6, 5, 60);
  nominal.sampling = bank::Sampling::nominal;
  const std::string common = "systems=10, N=100, order=10, radius=0.6, truth_length=60, seed=5";
  for (const auto& [spec, o] : std::vector<std::pair<std::string, bank::Options>>{
           {"bank(" + common + ", method=dt)", options(100, 10, 0.6, 5, 60, bank::Method::dt)},
           {"bank(" + common + ", sampling=nominal)", nominal}}) {
    CAPTURE(spec);
    const auto gen = make(spec);
    for (std::size_t i = 0; i < 10; ++i) {
      const auto rec = bank::draw_record(o, i);
      const auto d = gen->generate(i);
      REQUIRE(identical(d.truth, rec.g));
      const auto ref = long_division(rec.system, 60);
      CHECK(std::abs(static_cast<double>(ref[0])) < 1e-15);  // strictly proper: no direct term
      const double scale = rec.g.cwiseAbs().maxCoeff();
      for (Index k = 1; k <= 60; ++k) {
        CAPTURE(k);
        CHECK(std::abs(rec.g(k - 1) - static_cast<double>(ref[static_cast<std::size_t>(k)])) < 1e-13 * scale);
      }
    }
  }
}

TEST_CASE("the truth has unit H2 norm and a truncated FIR reproduces the noiseless output") {
  // Σ_{k≥1} g(k)² = 1: with radius 0.95 the tail beyond 2000 lags is below 1e-40.
  const auto long_truth = make("bank(systems=5, N=50, truth_length=2000, seed=9)");
  for (std::size_t i = 0; i < 5; ++i)
    CHECK(long_truth->generate(i).truth.squaredNorm() == doctest::Approx(1.0).epsilon(1e-10));

  // |y0(t) − Σ_{k=1..L} g(k) u(t−k)| ≤ max|u| Σ_{k>L} |g(k)| (plus rounding), for L = 100 (D4), 600 and N.
  for (const Index L : {Index{100}, Index{600}, Index{1000}}) {
    CAPTURE(L);
    const bank::Options o = options(1000, 30, 0.95, 13, L);
    for (std::uint64_t i = 0; i < 5; ++i) {
      const auto rec = bank::draw_record(o, i);
      const Index N = rec.u.size();
      const double umax = rec.u.cwiseAbs().maxCoeff();
      const double tail = L >= N - 1 ? 0.0 : tail_bound(rec.system, L);
      const double rounding = 1e-12 * tail_bound(rec.system, 0);
      double worst = 0.0;
      for (Index t = 0; t < N; ++t) {
        double fir = 0.0;
        for (Index k = 1; k <= std::min(L, t); ++k) fir += rec.g(k - 1) * rec.u(t - k);
        worst = std::max(worst, std::abs(rec.y0(t) - fir));
      }
      CHECK(worst <= umax * (tail + rounding));
      if (L >= 600) CHECK(worst < 1e-9 * rec.y0.cwiseAbs().maxCoeff());
    }
  }
}

TEST_CASE("the realised SNR of the bank averages snr") {
  // With truth_length ≥ samples the FIR sum reproduces y0 exactly (up to rounding), so e = y − Σ g u is the
  // noise and var(e)/var(y0) is known from the record alone. e = σ w with σ² = var(y0)/snr, so
  // q = snr var(e)/var(y0) = (1/N) Σ (w − w̄)² /1 has mean (N − 1)/N and variance 2(N − 1)/N² ≈ 2/N;
  // the mean of M records is within 4 sd = 4 √(2/(N M)) of (N − 1)/N.
  const Index N = 400;
  const std::size_t M = 80;
  for (const double snr : {1.0, 5.0}) {
    CAPTURE(snr);
    const auto gen = make("bank(systems=80, N=400, truth_length=400, seed=21, snr=" + std::to_string(snr) + ")");
    double q_sum = 0.0, ratio_sum = 0.0;
    for (std::size_t i = 0; i < M; ++i) {
      const auto d = gen->generate(i);
      Eigen::VectorXd y0 = Eigen::VectorXd::Zero(N);
      for (Index t = 0; t < N; ++t)
        for (Index k = 1; k <= t; ++k) y0(t) += d.truth(k - 1, 0) * d.data.u(t - k, 0);
      const Eigen::VectorXd e = d.data.y.col(0) - y0;
      const double ve = bank::sample_variance(e), vy0 = bank::sample_variance(y0);
      q_sum += snr * ve / vy0;
      ratio_sum += vy0 / ve;
    }
    const double expected = static_cast<double>(N - 1) / static_cast<double>(N);
    CHECK(std::abs(q_sum / M - expected) < 4.0 * std::sqrt(2.0 / static_cast<double>(N * M)));
    // The ratio the thesis quotes, var(y0)/var(e) = snr/q, has mean snr·N/(N − 3) (inverse χ²_{N−1}) and,
    // to first order, sd snr·√(2/N) per record: 4 sd of the mean of M records.
    const double ratio_expected = snr * static_cast<double>(N) / static_cast<double>(N - 3);
    CHECK(std::abs(ratio_sum / M - ratio_expected) < 4.0 * snr * std::sqrt(2.0 / static_cast<double>(N * M)));
  }
}

TEST_CASE("the rgs input has unit variance and no power outside the band") {
  for (const auto& nb : std::vector<std::pair<Index, double>>{{512, 0.8}, {501, 0.3}, {400, 1.0}, {1009, 0.5}}) {
    const Index N = nb.first;
    const double band = nb.second;
    CAPTURE(N);
    CAPTURE(band);
    const std::string spec = "bank(systems=12, N=" + std::to_string(N) + ", band=" + std::to_string(band) + ")";
    const auto gen = make(spec);
    const Index kmax = bank::band_bins(N, band);
    CHECK(kmax == static_cast<Index>(std::floor(band * static_cast<double>(N) / 2 + 1e-9)));
    double low = 0.0, high = 0.0;  // pooled in-band power, lower and upper half of the band
    Index low_bins = 0, high_bins = 0;
    for (std::size_t i = 0; i < 12; ++i) {
      const Eigen::VectorXd u = gen->generate(i).data.u.col(0);
      CHECK(std::abs(u.mean()) < 1e-12);
      CHECK(bank::sample_variance(u) == doctest::Approx(1.0).epsilon(1e-12));
      const auto P = periodogram(u);
      double in = 0.0, out = 0.0;
      for (Index k = 0; k <= N / 2; ++k) {
        const double p = P[static_cast<std::size_t>(k)];
        if (k >= 1 && k <= kmax) {
          in += p;
          if (2 * k <= kmax) {
            low += p;
            ++low_bins;
          } else {
            high += p;
            ++high_bins;
          }
        } else {
          out += p;
        }
      }
      CHECK(out < 1e-20 * in);  // out of band and DC: only rounding
    }
    // Each in-band bin is ≈ exponential with the same mean: the two halves agree within 5 sd of the difference
    // of two means of ≈ 12·kmax/2 exponentials (relative sd √(2/(12 kmax/2))).
    const double a = low / static_cast<double>(low_bins), b = high / static_cast<double>(high_bins);
    CHECK(std::abs(a / b - 1.0) < 5.0 * std::sqrt(2.0 / (12.0 * static_cast<double>(kmax) / 2.0)));
  }
}

TEST_CASE("the white input is flat with unit variance") {
  const Index N = 512;
  const std::size_t M = 20;
  const auto gen = make("bank(systems=20, N=512, input=white, seed=4)");
  std::vector<double> band_power(4, 0.0);
  std::vector<Index> band_bins(4, 0);
  double var_sum = 0.0;
  for (std::size_t i = 0; i < M; ++i) {
    const Eigen::VectorXd u = gen->generate(i).data.u.col(0);
    var_sum += bank::sample_variance(u);
    const auto P = periodogram(u);
    for (Index k = 1; k < N / 2; ++k) {
      const std::size_t q = static_cast<std::size_t>(4 * k / (N / 2));
      band_power[q] += P[static_cast<std::size_t>(k)];
      ++band_bins[q];
    }
  }
  // i.i.d. N(0, 1): E P(k) = 1 in every bin (k ≠ 0, N/2), each ≈ exponential; 5 sd of each quarter's mean.
  for (std::size_t q = 0; q < 4; ++q) {
    CAPTURE(q);
    const double n = static_cast<double>(band_bins[q]);
    CHECK(std::abs(band_power[q] / n - 1.0) < 5.0 / std::sqrt(n));
  }
  // sample variance of M·N unit normals: sd ≈ √(2/(M N))
  CHECK(std::abs(var_sum / M - 1.0) < 5.0 * std::sqrt(2.0 / static_cast<double>(M * N)));
}

TEST_CASE("records are reproducible from (seed, index) alone") {
  for (const std::string method : {"ct", "dt"}) {
    CAPTURE(method);
    const std::string spec = "bank(systems=10, N=200, seed=7, method=" + method + ")";
    const auto a = make(spec);
    const auto b = make("bank(seed=7, method=" + method + ", N=200, systems=10)");  // same canonical spec, other order
    const auto later = make(spec);
    const GeneratedData first7 = later->generate(7);  // before any other index
    for (std::size_t i = 0; i < 10; ++i) {
      const auto x = a->generate(i), y = b->generate(i);
      CHECK(identical(x.data.u, y.data.u));
      CHECK(identical(x.data.y, y.data.y));
      CHECK(identical(x.truth, y.truth));
    }
    const auto again7 = a->generate(7);
    CHECK(identical(first7.data.u, again7.data.u));
    CHECK(identical(first7.data.y, again7.data.y));
    CHECK(identical(first7.truth, again7.truth));
    // different indices and seeds differ
    for (std::size_t i = 1; i < 10; ++i) {
      CHECK(!identical(a->generate(0).data.u, a->generate(i).data.u));
      CHECK(!identical(a->generate(0).truth, a->generate(i).truth));
    }
    const auto other_seed = make("bank(systems=10, N=200, seed=8, method=" + method + ")");
    CHECK(!identical(other_seed->generate(0).truth, a->generate(0).truth));
    CHECK(!identical(other_seed->generate(0).data.u, a->generate(0).data.u));
    // the system does not depend on samples, input or snr; the input does not depend on snr
    const auto longer = make("bank(systems=10, N=2500, input=white, snr=5, seed=7, method=" + method + ")");
    const auto noisier = make("bank(systems=10, N=200, snr=0.2, seed=7, method=" + method + ")");
    for (std::size_t i : {0U, 3U, 9U}) {
      CHECK(identical(longer->generate(i).truth, a->generate(i).truth));
      CHECK(identical(noisier->generate(i).data.u, a->generate(i).data.u));
      CHECK(!identical(noisier->generate(i).data.y, a->generate(i).data.y));
    }
  }
  // the two methods draw different systems from the same stream; the input does not depend on the method
  const auto ct = make("bank(systems=3, N=200, seed=7)"), dt = make("bank(systems=3, N=200, seed=7, method=dt)");
  CHECK(!identical(ct->generate(0).truth, dt->generate(0).truth));
  CHECK(identical(ct->generate(0).data.u, dt->generate(0).data.u));
}

TEST_CASE("the random numbers follow the documented library-independent algorithm") {
  // std::mt19937_64 seeded by std::seed_seq{seed lo, seed hi, index lo, index hi, stream} (standard-defined),
  // uniforms (x >> 11)·2^-53, normals Box–Muller r cos, r sin with r = √(−2 ln U1), U1 = ((x1 >> 11) + 1)·2^-53.
  const std::uint64_t seed = 0x123456789abcdefULL, index = 0xfedcba987ULL;
  std::seed_seq seq{static_cast<std::uint32_t>(seed & 0xffffffffU), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(index & 0xffffffffU), static_cast<std::uint32_t>(index >> 32), 2U};
  std::mt19937_64 engine(seq);
  bank::Random rng(seed, index, bank::Stream::noise);
  for (int pair = 0; pair < 50; ++pair) {
    const double u1 = static_cast<double>((engine() >> 11) + 1) / 9007199254740992.0;
    const double u2 = static_cast<double>(engine() >> 11) / 9007199254740992.0;
    const double r = std::sqrt(-2.0 * std::log(u1));
    CHECK(rng.normal() == r * std::cos(2.0 * std::numbers::pi * u2));
    CHECK(rng.normal() == r * std::sin(2.0 * std::numbers::pi * u2));
  }
  CHECK(rng.uniform() == static_cast<double>(engine() >> 11) / 9007199254740992.0);
  // below(m) is unbiased on {0..m−1}: 6000 draws from 6 values, each count within 5 sd of 1000
  std::vector<int> counts(6, 0);
  for (int i = 0; i < 6000; ++i) ++counts[static_cast<std::size_t>(rng.below(6))];
  for (int c : counts) CHECK(std::abs(c - 1000) < 5 * std::sqrt(6000.0 * (1.0 / 6) * (5.0 / 6)));
  // the streams of one record differ
  bank::Random s0(1, 0, bank::Stream::system), s1(1, 0, bank::Stream::input), s2(1, 1, bank::Stream::system);
  const auto x0 = s0.bits(), x1 = s1.bits(), x2 = s2.bits();
  CHECK(x0 != x1);
  CHECK(x0 != x2);
}

TEST_CASE("bad parameters are spec errors with the caret on the parameter") {
  expect_caret("bank(radius=1)", "radius=", "1");
  expect_caret("bank(radius=1.5)", "radius=", "1.5");
  expect_caret("bank(radius=0)", "radius=", "0");
  expect_caret("bank(band=0)", "band=", "0");
  expect_caret("bank(band=-0.2)", "band=", "-0.2");
  expect_caret("bank(band=1.2)", "band=", "1.2");
  expect_caret("bank(snr=0)", "snr=", "0");
  expect_caret("bank(snr=-1)", "snr=", "-1");
  expect_caret("bank(N=5)", "N=", "5");
  expect_caret("bank(systems=0)", "systems=", "0");
  expect_caret("bank(order=0)", "order=", "0");
  expect_caret("bank(truth_length=0)", "truth_length=", "0");
  expect_caret("bank(input=pink)", "input=", "pink");
  // found by the factory after binding
  expect_caret("bank(order=10, min_order=12)", "min_order=", "12");
  expect_caret("bank(radius=0.5, min_radius=0.5)", "min_radius=", "0.5");
  expect_caret("bank(N=10, band=0.1)", "band=", "0.1");
  expect_caret("bank(method=rss)", "method=", "rss");
  expect_caret("bank(sampling=hz)", "sampling=", "hz");
  expect_caret("bank(min_radius=0.3)", "min_radius=", "0.3");  // method=ct draws no moduli
  expect_caret("bank(method=dt, sampling=nominal)", "sampling=", "nominal");
  CHECK_NOTHROW((void)make("bank(method=dt, min_radius=0.3)"));
  CHECK_NOTHROW((void)make("bank(min_radius=0)"));
  // the same band is fine for white input and for a longer record
  CHECK_NOTHROW((void)make("bank(N=10, band=0.1, input=white)"));
  CHECK_NOTHROW((void)make("bank(N=20, band=0.1)"));
}

TEST_CASE("bayesid simulate writes the bank's records and truths") {
  const auto dir = bayesid::test::temp_dir("bank-simulate");
  const std::string spec = "bank(systems=3, N=200, seed=7)";
  const auto r = bayesid::test::run_cli({"simulate", "--spec", spec, "--out", dir.string()});
  CAPTURE(r.err);
  REQUIRE(r.code == 0);
  const auto gen = make(spec);
  for (std::size_t i = 0; i < 3; ++i) {
    const std::string stem = "00" + std::to_string(i + 1);
    const auto data = bayesid::read_table(dir / (stem + ".csv"));
    CHECK(data.names == std::vector<std::string>{"u", "y"});
    REQUIRE(data.values.rows() == 200);
    const auto truth = bayesid::read_table(dir / (stem + ".truth.csv"));
    CHECK(truth.names == std::vector<std::string>{"g"});
    REQUIRE(truth.values.rows() == 100);
    // shortest round-trip text: the files hold the generator's values exactly
    const auto d = gen->generate(i);
    CHECK(identical(data.values.col(0), d.data.u));
    CHECK(identical(data.values.col(1), d.data.y));
    CHECK(identical(truth.values, d.truth));
  }
  CHECK(!std::filesystem::exists(dir / "004.csv"));
  const std::string canonical = Registry::instance().bind_text(spec, Kind::dataset)->canonical();
  CHECK(bayesid::test::read_file(dir / "spec.txt") == canonical + "\n");

  // a bad spec: exit code 2 and a caret line on stderr, nothing written
  const auto bad_dir = bayesid::test::temp_dir("bank-simulate-bad");
  const auto bad = bayesid::test::run_cli({"simulate", "--spec", "bank(radius=1.5)", "--out", bad_dir.string()});
  CHECK(bad.code == 2);
  CHECK(bad.err.find("radius") != std::string::npos);
  CHECK(bad.err.find('^') != std::string::npos);
  CHECK(!std::filesystem::exists(bad_dir / "001.csv"));

  // the listing documents the generator
  const auto listing = bayesid::test::run_cli({"plugins", "bank"});
  CHECK(listing.code == 0);
  CHECK(listing.out.find("min_radius") != std::string::npos);
  CHECK(listing.out.find("truth_length") != std::string::npos);
}

// ---------------------------------------------------------------- method=ct

namespace {

// The continuous-time system as dense matrices (A n×n, B n×1, C 1×n), in the documented mode order.
struct Dense {
  Eigen::MatrixXd A, B, C;
};

Dense dense(const bank::ContinuousSystem& c) {
  const Index n = c.order();
  Dense d{Eigen::MatrixXd::Zero(n, n), Eigen::MatrixXd::Zero(n, 1), Eigen::MatrixXd::Zero(1, n)};
  Index i = 0;
  for (const auto& m : c.reals) {
    d.A(i, i) = m.lambda;
    d.B(i, 0) = m.b;
    d.C(0, i) = m.c;
    ++i;
  }
  for (const auto& m : c.pairs) {
    d.A(i, i) = d.A(i + 1, i + 1) = m.sigma;
    d.A(i, i + 1) = m.omega;
    d.A(i + 1, i) = -m.omega;
    d.B(i, 0) = m.b1;
    d.B(i + 1, 0) = m.b2;
    d.C(0, i) = m.c1;
    d.C(0, i + 1) = m.c2;
    i += 2;
  }
  return d;
}

// |C (iωI − A)^{-1} B| by a dense complex LU solve (no modal formula).
double dense_gain(const Dense& d, double omega) {
  const Index n = d.A.rows();
  const Eigen::MatrixXcd M = std::complex<double>(0.0, omega) * Eigen::MatrixXcd::Identity(n, n) - d.A.cast<std::complex<double>>();
  const Eigen::VectorXcd x = M.partialPivLu().solve(d.B.cast<std::complex<double>>());
  return std::abs((d.C.cast<std::complex<double>>() * x)(0, 0));
}

// The bandwidth that a sampling period stands for, inverting each documented rule.
double bandwidth_of(bank::Sampling sampling, double ts) {
  return sampling == bank::Sampling::matlab ? 1.0 / (6.0 * std::numbers::pi * ts) : 2.0 * std::numbers::pi / (3.0 * ts);
}

bank::ContinuousDraw draw_ct(const bank::Options& o, std::uint64_t index) {
  bank::Random rng(o.seed, index, bank::Stream::system);
  return bank::draw_continuous(o, rng);
}

}  // namespace

TEST_CASE("method=ct: every pole lies strictly inside the radius, is e^(lambda Ts) of a continuous pole, and the order range is honoured") {
  struct Case {
    bank::Options o;
    int records;
  };
  std::vector<Case> cases;
  cases.push_back({options(50, 30, 0.95, 1), 40});  // D4
  bank::Options ranged = options(50, 20, 0.95, 2);
  ranged.min_order = 3;
  cases.push_back({ranged, 60});
  bank::Options tight = options(50, 30, 0.5, 3);  // sampling=nominal: a radius well below 0.95 is reachable
  tight.sampling = bank::Sampling::nominal;
  cases.push_back({tight, 30});
  for (const auto& c : cases) {
    const bank::Options& o = c.o;
    CAPTURE(o.order);
    CAPTURE(o.radius);
    std::set<int> orders;
    int rejected = 0;
    for (int i = 0; i < c.records; ++i) {
      CAPTURE(i);
      const auto d = draw_ct(o, static_cast<std::uint64_t>(i));
      // draw_system is the same draw
      bank::Random rng(o.seed, static_cast<std::uint64_t>(i), bank::Stream::system);
      REQUIRE(identical(bank::draw_system(o, rng).impulse_response(30), d.sampled.impulse_response(30)));
      REQUIRE(d.attempts >= 1);
      REQUIRE(d.attempts <= bank::max_ct_attempts);
      rejected += d.attempts - 1;
      REQUIRE(d.continuous.order() == d.sampled.order());
      REQUIRE(d.continuous.reals.size() == d.sampled.reals.size());
      if (o.min_order) {
        CHECK(d.sampled.order() >= *o.min_order);
        CHECK(d.sampled.order() <= o.order);
      } else {
        CHECK(d.sampled.order() == o.order);
      }
      orders.insert(d.sampled.order());
      // continuous poles are stable; discrete poles are strictly inside the radius
      for (const auto& p : d.continuous.poles()) CHECK(p.real() < 0.0);
      for (const auto& m : d.continuous.pairs) CHECK(m.omega > 0.0);
      for (const auto& z : d.sampled.poles()) CHECK(std::abs(z) < o.radius);
      // z = e^{λ Ts} mode by mode (a pair up to conjugation: the angle is folded into [0, π])
      for (std::size_t k = 0; k < d.continuous.reals.size(); ++k)
        CHECK(d.sampled.reals[k].p == doctest::Approx(std::exp(d.continuous.reals[k].lambda * d.ts)).epsilon(1e-14));
      for (std::size_t k = 0; k < d.continuous.pairs.size(); ++k) {
        const auto& cm = d.continuous.pairs[k];
        const auto& dm = d.sampled.pairs[k];
        const std::complex<double> z = std::exp(std::complex<double>(cm.sigma, cm.omega) * d.ts);
        CHECK(dm.w >= 0.0);
        CHECK(std::abs(std::complex<double>(dm.a, dm.w) - std::complex<double>(z.real(), std::abs(z.imag()))) <=
              1e-12 * std::abs(z) + 1e-300);
        CHECK(dm.theta >= 0.0);
        CHECK(dm.theta <= std::numbers::pi);
      }
      CHECK(d.sampled.h2_squared() == doctest::Approx(1.0).epsilon(1e-12));
      CHECK(d.ts > 0.0);
      CHECK(d.ts == doctest::Approx(bank::sampling_period(o.sampling, d.bandwidth)).epsilon(1e-15));
    }
    if (o.min_order) CHECK(orders.size() >= 9);  // 60 draws of 18 equally likely orders (see the dt test)
    MESSAGE("order " << o.order << ", radius " << o.radius << ": " << rejected << " rejected draws for " << c.records
                     << " records");
  }
}

TEST_CASE("method=ct: the system is the zero-order-hold sampling of its continuous-time system (matrix exponential)") {
  // Van Loan: exp([[A, B], [0, 0]] Ts) = [[Φ, Γ], [0, 1]] with Φ = e^{A Ts}, Γ = ∫_0^Ts e^{A s} ds B, so the ZOH
  // system has g(k) = C Φ^{k−1} Γ. Eigen's matrix exponential (Padé with scaling and squaring) on the dense
  // realisation is independent of the modal closed forms in sample_zoh.
  int folded = 0;  // pair angles ω Ts beyond π (aliased), which sample_zoh folds
  for (const auto sampling : {bank::Sampling::matlab, bank::Sampling::nominal}) {
    bank::Options o = options(50, 6, sampling == bank::Sampling::matlab ? 0.95 : 0.9, 11);
    o.sampling = sampling;
    for (std::uint64_t i = 0; i < 20; ++i) {
      CAPTURE(i);
      const auto d = draw_ct(o, i);
      for (const auto& m : d.continuous.pairs)
        if (std::fmod(m.omega * d.ts, 2.0 * std::numbers::pi) > std::numbers::pi) ++folded;
      const Dense c = dense(d.continuous);
      const Index n = c.A.rows();
      Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n + 1, n + 1);
      M.topLeftCorner(n, n) = c.A * d.ts;
      M.topRightCorner(n, 1) = c.B * d.ts;
      const Eigen::MatrixXd E = M.exp();
      const Eigen::MatrixXd Phi = E.topLeftCorner(n, n);
      Eigen::MatrixXd x = E.topRightCorner(n, 1);  // Φ^{k−1} Γ
      const Index L = 60;
      const Eigen::VectorXd g = d.sampled.impulse_response(L);
      const double scale = g.cwiseAbs().maxCoeff();
      for (Index k = 1; k <= L; ++k) {
        CAPTURE(k);
        CHECK(std::abs((c.C * x)(0, 0) - g(k - 1)) < 1e-10 * scale);
        x = Phi * x;
      }
    }
  }
  CHECK(folded > 0);  // the fold was exercised
}

TEST_CASE("method=ct: the sampling period follows the 3 dB bandwidth of the continuous system") {
  const double drop = std::pow(10.0, -3.0 / 20.0);
  // Closed forms: 1/(s + a) has |G(iω)|² = 1/(a² + ω²), so ω_bw = a √(10^{0.3} − 1); m/(s² + s + m) has
  // |G|² = m²/((m − x)² + x), x = ω², so ω_bw² is the larger root of x² − (2m − 1) x + m² (1 − 10^{0.3}) = 0.
  for (const double a : {0.3, 1.0, 7.0}) {
    bank::ContinuousSystem s;
    s.reals.push_back({-a, 1.0, 2.0});
    const auto bw = bank::bandwidth(s);
    REQUIRE(bw);
    CHECK(*bw == doctest::Approx(a * std::sqrt(std::pow(10.0, 0.3) - 1.0)).epsilon(1e-12));
  }
  for (const double m : {1.0, 2.0, 5.0}) {
    bank::ContinuousSystem s;  // pair −1/2 ± i√(m − 1/4), b = (1, 0), c = (0, −m/ω): numerator ω β = m
    const double omega = std::sqrt(m - 0.25);
    s.pairs.push_back({-0.5, omega, 1.0, 0.0, 0.0, -m / omega});
    CHECK(std::abs(s.response(0.0) - 1.0) < 1e-14);
    const double p = 2 * m - 1, q = m * m * (1 - std::pow(10.0, 0.3));
    const auto bw = bank::bandwidth(s);
    REQUIRE(bw);
    CHECK(*bw == doctest::Approx(std::sqrt((p + std::sqrt(p * p - 4 * q)) / 2)).epsilon(1e-12));
  }
  {  // G(0) = 1/1 − 2/2 = 0: no bandwidth (such draws are rejected)
    bank::ContinuousSystem s;
    s.reals.push_back({-1.0, 1.0, 1.0});
    s.reals.push_back({-2.0, 1.0, -2.0});
    CHECK(!bank::bandwidth(s));
  }
  // Drawn systems: |G(iω_bw)| = 10^{-3/20} |G(0)| at the bandwidth that the sampling period stands for, and no
  // lower frequency of a grid ten times finer than the generator's is below the threshold (the first crossing).
  for (const auto sampling : {bank::Sampling::matlab, bank::Sampling::nominal}) {
    bank::Options o = options(50, 30, 0.95, 17);
    o.sampling = sampling;
    for (std::uint64_t i = 0; i < 8; ++i) {
      CAPTURE(i);
      const auto d = draw_ct(o, i);
      const Dense c = dense(d.continuous);
      const double wbw = bandwidth_of(sampling, d.ts);
      CHECK(wbw == doctest::Approx(d.bandwidth).epsilon(1e-14));
      const double dc = dense_gain(c, 0.0);
      CHECK(dense_gain(c, wbw) == doctest::Approx(drop * dc).epsilon(1e-9));
      // the scan uses the modal response(), checked against the dense solve first
      for (double w = 1e-3 * wbw; w < 1e3 * wbw; w *= 2.0)
        CHECK(std::abs(d.continuous.response(std::complex<double>(0.0, w))) == doctest::Approx(dense_gain(c, w)).epsilon(1e-9));
      double lowest = std::numeric_limits<double>::infinity();
      for (double w = 1e-4 * wbw; w < wbw * (1 - 1e-9); w *= std::pow(10.0, 1.0 / 4000))
        lowest = std::min(lowest, std::abs(d.continuous.response(std::complex<double>(0.0, w))));
      CHECK(lowest >= drop * dc * (1 - 1e-9));
    }
  }
}

TEST_CASE("method=ct: draws are reproducible from (seed, index), rejections included") {
  const bank::Options o = options(50, 30, 0.95, 23);
  int with_rejections = 0;
  for (std::uint64_t i = 0; i < 12; ++i) {
    const auto a = draw_ct(o, i), b = draw_ct(o, i);
    if (a.attempts > 1) ++with_rejections;
    CHECK(a.attempts == b.attempts);
    CHECK(a.ts == b.ts);
    CHECK(identical(a.sampled.impulse_response(100), b.sampled.impulse_response(100)));
    const auto rec = bank::draw_record(o, i);  // the record's system is this draw
    CHECK(identical(rec.g, a.sampled.impulse_response(100)));
  }
  CHECK(with_rejections > 0);  // about nine in ten D4 candidates are rejected under sampling=matlab
  // a draw does not depend on N, input, snr or truth_length
  bank::Options other = o;
  other.samples = 999;
  other.rgs = false;
  other.snr = 7.0;
  other.truth_length = 5;
  for (std::uint64_t i : {0U, 5U}) CHECK(identical(draw_ct(o, i).sampled.impulse_response(50), draw_ct(other, i).sampled.impulse_response(50)));
}

TEST_CASE("method=ct: an unreachable radius is a NumericalError, not a hang") {
  // A first-order system sampled with Ts = 1/(6π ω_bw) has its pole at e^{−1/(6π·0.9976)} ≈ 0.948 whatever it is.
  const auto g = make("bank(systems=1, N=50, order=1, radius=0.9)");
  CHECK_THROWS_AS((void)g->generate(0), bayesid::NumericalError);
  bank::Random rng(1, 0, bank::Stream::system);
  const auto d = bank::draw_continuous(options(50, 1, 0.95, 1), rng);
  CHECK(d.sampled.reals.at(0).p == doctest::Approx(std::exp(-1.0 / (6.0 * std::numbers::pi * std::sqrt(std::pow(10.0, 0.3) - 1.0)))).epsilon(1e-12));
}

TEST_CASE("method=ct puts more of the output energy in the band [0, 0.8] than method=dt") {
  // With a white input the periodogram of y0 estimates |G(e^{iω})|²; the share of y0's power at normalised
  // frequencies 2k/N ≤ 0.8 is the share a band-limited rgs input [0, 0.8] can excite. Systems sampled at 3 times
  // their bandwidth keep most of it in the band; drss-like poles at uniform angles put much of it above. The
  // relation is checked on the means of M records each, against 3 standard errors of their difference.
  const Index N = 512;
  const std::size_t M = 40;
  const Index kmax = bank::band_bins(N, 0.8);
  auto shares = [&](bank::Method method) {
    bank::Options o = options(N, 30, 0.95, 31, 100, method);
    o.rgs = false;
    std::vector<double> out;
    for (std::size_t i = 0; i < M; ++i) {
      const auto rec = bank::draw_record(o, i);
      const auto P = periodogram(rec.y0);
      double in = 0.0, all = 0.0;
      for (Index k = 1; k <= N / 2; ++k) {
        all += P[static_cast<std::size_t>(k)];
        if (k <= kmax) in += P[static_cast<std::size_t>(k)];
      }
      out.push_back(in / all);
    }
    return out;
  };
  auto mean = [](const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size()); };
  auto var = [&](const std::vector<double>& v) {
    const double m = mean(v);
    double s = 0.0;
    for (double x : v) s += (x - m) * (x - m);
    return s / static_cast<double>(v.size() - 1);
  };
  const auto ct = shares(bank::Method::ct), dt = shares(bank::Method::dt);
  const double se = std::sqrt((var(ct) + var(dt)) / static_cast<double>(M));
  MESSAGE("in-band share of y0 power: ct " << mean(ct) << ", dt " << mean(dt) << " (se of the difference " << se << ")");
  CHECK(mean(ct) - mean(dt) > 3.0 * se);
}

TEST_CASE("method=dt records are bit-identical to the bank before method=ct existed") {
  // FNV-1a (64 bit) over the bytes of every double of u, y and the truth, records 0..count−1 in order, and a few
  // exact values, recorded from a build of the generator before `method` was added (bank2 branch, commit 40f01e8).
  // They depend on libm (log, sin, cos, sqrt, hypot) and Eigen's FFT giving the same bits, as the schema says.
  auto fnv = [](std::uint64_t h, const Eigen::MatrixXd& m) {
    for (Index j = 0; j < m.cols(); ++j)
      for (Index i = 0; i < m.rows(); ++i) {
        const double v = m(i, j);
        std::uint64_t bits = 0;
        std::memcpy(&bits, &v, sizeof bits);
        for (int k = 0; k < 8; ++k) {
          h ^= (bits >> (8 * k)) & 0xffU;
          h *= 0x100000001b3ULL;
        }
      }
    return h;
  };
  struct Reference {
    std::string spec;
    std::uint64_t u, y, g;
    double g1, g10, y_last, u0;
  };
  const std::vector<Reference> references{
      {"bank(systems=5, N=300, seed=1, method=dt)", 0xff2b75fa39575e27ULL, 0xcc57c6e0a6d4c918ULL,
       0x071b653db3bf30fbULL, 0x1.884172cf958e8p-4, -0x1.359f1b28d5045p-7, 0x1.36062cccfa83bp+0,
       -0x1.430b432d4d229p+0},
      {"bank(systems=5, N=200, order=20, min_order=3, radius=0.5, min_radius=0.4, seed=2, snr=5, method=dt)",
       0x05c46d681b888b99ULL, 0x943fe097e61e2f5dULL, 0x2a85e55826aaa6f3ULL, -0x1.ebbbcabae35d3p-1,
       0x1.1f6c5e880faaap-14, -0x1.7b34501fee144p-1, 0x1.aa8796a2f4f26p+0},
      {"bank(systems=3, N=256, input=white, seed=3, truth_length=50, method=dt)", 0xe39a5736ccce6592ULL,
       0x3e20aa3e9bee28a1ULL, 0x13b9ceaa9585057eULL, 0x1.4110ea6017d8cp-2, 0x1.a0ea04682858dp-3,
       0x1.c1801a6b87a6ap+0, 0x1.ad324c01efeedp-2}};
  for (const auto& r : references) {
    CAPTURE(r.spec);
    const auto g = make(r.spec);
    std::uint64_t hu = 0xcbf29ce484222325ULL, hy = hu, hg = hu;
    for (std::size_t i = 0; i < g->count(); ++i) {
      const auto d = g->generate(i);
      hu = fnv(hu, d.data.u);
      hy = fnv(hy, d.data.y);
      hg = fnv(hg, d.truth);
      if (i == 0) {
        CHECK(d.truth(0, 0) == r.g1);
        CHECK(d.truth(9, 0) == r.g10);
        CHECK(d.data.y(d.data.y.rows() - 1, 0) == r.y_last);
        CHECK(d.data.u(0, 0) == r.u0);
      }
    }
    CHECK(hu == r.u);
    CHECK(hy == r.y);
    CHECK(hg == r.g);
  }
}

TEST_CASE("tvbank (§4.4): the first system until the switch, then it with two added poles and zeros") {
  namespace bk = bayesid::bank;
  bk::Options o;
  o.samples = 3000;
  o.seed = 44;
  for (std::uint64_t index : {0u, 1u, 2u}) {
    CAPTURE(index);
    const bk::SwitchRecord r = bk::draw_switch_record(o, 1000, index);
    // The first system is bank's record `index` (same stream, drawn first).
    bk::Random rng(o.seed, index, bk::Stream::system);
    const bk::System s = bk::draw_system(o, rng);
    REQUIRE(s.order() == r.first.order());
    CHECK(r.second.order() == r.first.order() + 2);  // a real order change
    CHECK(r.first.h2_squared() == doctest::Approx(1.0).epsilon(1e-10));
    CHECK(r.second.h2_squared() == doctest::Approx(1.0).epsilon(1e-10));
    // Every pole inside the radius; the added pair's residue is not zero (no cancellation).
    for (const auto& p : r.second.poles()) CHECK(std::abs(p) < o.radius);
    const auto res = r.second.residues();
    CHECK(std::abs(res.back()) > 1e-6);
    // y0: the first system's output up to the switch, the second's after.
    const Eigen::VectorXd a = r.first.simulate(r.u), b = r.second.simulate(r.u);
    CHECK((r.y0.head(1000) - a.head(1000)).norm() == 0.0);
    CHECK((r.y0.tail(2000) - b.tail(2000)).norm() == 0.0);
    // A visible change of the impulse (and so frequency) response; the noise at SNR 1.
    CHECK((r.g2 - r.g1).norm() > 0.3 * r.g1.norm());
    CHECK(bk::sample_variance(r.y0) / bk::sample_variance(r.e) == doctest::Approx(1.0).epsilon(0.1));
  }
  // The generator: truth=both (default) hands both as regimes g@1, g@1001 with g2 in force
  // at the end, truth=second g2 alone, truth=first g1; the data are the same.
  auto& registry = bayesid::Registry::instance();
  const auto both = registry.create<DatasetGenerator>(*registry.bind_text("tvbank(systems=2, seed=44)", bayesid::Kind::dataset));
  const auto second =
      registry.create<DatasetGenerator>(*registry.bind_text("tvbank(systems=2, seed=44, truth=second)", bayesid::Kind::dataset));
  const auto first =
      registry.create<DatasetGenerator>(*registry.bind_text("tvbank(systems=2, seed=44, truth=first)", bayesid::Kind::dataset));
  const auto g2 = second->generate(1), g1 = first->generate(1);
  const bk::SwitchRecord r = bk::draw_switch_record(o, 1000, 1);
  CHECK(g2.data.y == g1.data.y);
  CHECK(g2.truth.col(0) == r.g2);
  CHECK(g1.truth.col(0) == r.g1);
  CHECK(g2.truths.empty());
  const auto gb = both->generate(1);
  CHECK(gb.data.y == g2.data.y);
  CHECK(gb.truth.col(0) == r.g2);
  REQUIRE(gb.truths.size() == 2);
  CHECK(gb.truths[0].from == 1);
  CHECK(gb.truths[0].g.col(0) == r.g1);
  CHECK(gb.truths[1].from == 1001);
  CHECK(gb.truths[1].g.col(0) == r.g2);
  CHECK_THROWS_AS(registry.create<DatasetGenerator>(*registry.bind_text("tvbank(N=500, switch=600)", bayesid::Kind::dataset)),
                  bayesid::SpecError);
}
