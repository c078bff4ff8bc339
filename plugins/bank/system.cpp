// bank — random systems and signals; the algorithm is documented in system.hpp.
#include "system.hpp"

#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <cmath>
#include <limits>
#include <numbers>
#include <unsupported/Eigen/FFT>

namespace bayesid::bank {

using Eigen::Index;
using cplx = std::complex<double>;

// ---------------------------------------------------------------- random numbers

namespace {

std::mt19937_64 seeded(std::uint64_t seed, std::uint64_t index, Stream stream) {
  // std::seed_seq keeps the low 32 bits of each value; both generate() and the
  // engine's constructor from a seed sequence are specified by the standard.
  std::seed_seq seq{static_cast<std::uint32_t>(seed & 0xffffffffU), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(index & 0xffffffffU), static_cast<std::uint32_t>(index >> 32),
                    static_cast<std::uint32_t>(stream)};
  return std::mt19937_64(seq);
}

constexpr double two_to_minus_53 = 1.0 / 9007199254740992.0;  // 2^-53

}  // namespace

Random::Random(std::uint64_t seed, std::uint64_t index, Stream stream) : engine_(seeded(seed, index, stream)) {}

double Random::uniform() { return static_cast<double>(bits() >> 11) * two_to_minus_53; }

std::uint64_t Random::below(std::uint64_t m) {
  if (m <= 1) return 0;
  const std::uint64_t rest = (0 - m) % m;  // 2^64 mod m
  const std::uint64_t limit = 0 - rest;    // 2^64 − rest (0 stands for 2^64 when rest = 0)
  for (;;) {
    const std::uint64_t x = bits();
    if (rest == 0 || x < limit) return x % m;
  }
}

double Random::normal() {
  if (spare_) {
    const double z = *spare_;
    spare_.reset();
    return z;
  }
  const double u1 = static_cast<double>((bits() >> 11) + 1) * two_to_minus_53;  // (0, 1]
  const double u2 = static_cast<double>(bits() >> 11) * two_to_minus_53;        // [0, 1)
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double angle = 2.0 * std::numbers::pi * u2;
  spare_ = r * std::sin(angle);
  return r * std::cos(angle);
}

// ---------------------------------------------------------------- the system

std::vector<cplx> System::poles() const {
  std::vector<cplx> p;
  p.reserve(static_cast<std::size_t>(order()));
  for (const auto& m : reals) p.emplace_back(m.p, 0.0);
  for (const auto& m : pairs) {
    p.emplace_back(m.a, m.w);
    p.emplace_back(m.a, -m.w);
  }
  return p;
}

std::vector<cplx> System::residues() const {
  // Real pole: c b / (z − p). Pair block: c^T (zI − A)^{-1} b = ((z − a) α + w β) / ((z − a)² + w²)
  // with α = c1 b1 + c2 b2, β = c1 b2 − c2 b1, whose residue at a + iw is (α − iβ)/2.
  std::vector<cplx> r;
  r.reserve(static_cast<std::size_t>(order()));
  for (const auto& m : reals) r.emplace_back(m.c * m.b, 0.0);
  for (const auto& m : pairs) {
    const double alpha = m.c1 * m.b1 + m.c2 * m.b2, beta = m.c1 * m.b2 - m.c2 * m.b1;
    r.emplace_back(alpha / 2, -beta / 2);
    r.emplace_back(alpha / 2, beta / 2);
  }
  return r;
}

double System::h2_squared() const {
  // g(k) = Σ_i r_i p_i^{k−1}, so Σ_{k≥1} g(k)² = Σ_{i,j} r_i conj(r_j) Σ_k (p_i conj(p_j))^{k−1}.
  const auto p = poles();
  const auto r = residues();
  double sum = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = 0; j < p.size(); ++j)
      sum += (r[i] * std::conj(r[j]) / (1.0 - p[i] * std::conj(p[j]))).real();
  return sum;
}

void System::scale_output(double factor) {
  for (auto& m : reals) m.c *= factor;
  for (auto& m : pairs) {
    m.c1 *= factor;
    m.c2 *= factor;
  }
}

Eigen::VectorXd System::simulate(const Eigen::VectorXd& u) const {
  // y0(t) = C x(t), x(t+1) = A x(t) + B u(t), x(0) = 0; one mode at a time.
  const Index N = u.size();
  Eigen::VectorXd y = Eigen::VectorXd::Zero(N);
  for (const auto& m : reals) {
    double x = 0.0;
    for (Index t = 0; t < N; ++t) {
      y(t) += m.c * x;
      x = m.p * x + m.b * u(t);
    }
  }
  for (const auto& m : pairs) {
    double x1 = 0.0, x2 = 0.0;
    for (Index t = 0; t < N; ++t) {
      y(t) += m.c1 * x1 + m.c2 * x2;
      const double n1 = m.a * x1 + m.w * x2 + m.b1 * u(t);
      const double n2 = -m.w * x1 + m.a * x2 + m.b2 * u(t);
      x1 = n1;
      x2 = n2;
    }
  }
  return y;
}

Eigen::VectorXd System::impulse_response(Index length) const {
  Eigen::VectorXd delta = Eigen::VectorXd::Zero(length + 1);
  delta(0) = 1.0;
  return simulate(delta).tail(length);
}

namespace {

// Step 1 (both methods): the order, `order` or uniform on {min_order, ..., order}.
int draw_order(const Options& o, Random& rng) {
  int n = o.order;
  if (o.min_order)
    n = *o.min_order + static_cast<int>(rng.below(static_cast<std::uint64_t>(o.order - *o.min_order + 1)));
  return n;
}

// method=dt, steps 2–5 (unchanged since before method=ct existed: old banks stay reproducible).
System draw_dt(const Options& o, Random& rng) {
  const int n = draw_order(o, rng);
  // Step 2: the pole layout (drss: each slot complex with probability 1/2, paired).
  int complex_slots = 0;
  for (int i = 0; i < n; ++i)
    if (rng.uniform() < 0.5) ++complex_slots;
  const int npairs = complex_slots / 2;
  const int nreals = n - 2 * npairs;
  // Step 3: moduli uniform on [min_radius, radius), strictly below radius.
  auto modulus = [&] {
    double rho = o.min_radius + (o.radius - o.min_radius) * rng.uniform();
    if (rho >= o.radius) rho = std::nextafter(o.radius, 0.0);
    return rho;
  };
  System s;
  s.pairs.resize(static_cast<std::size_t>(npairs));
  s.reals.resize(static_cast<std::size_t>(nreals));
  for (auto& m : s.pairs) {
    m.rho = modulus();
    m.theta = std::numbers::pi * rng.uniform();
    m.a = m.rho * std::cos(m.theta);
    m.w = m.rho * std::sin(m.theta);
    // The poles are a ± iw as stored; rounding must not lift |a + iw| to the radius.
    while (std::hypot(m.a, m.w) >= o.radius) {
      m.rho = std::nextafter(m.rho, 0.0);
      m.a = m.rho * std::cos(m.theta);
      m.w = m.rho * std::sin(m.theta);
    }
  }
  for (auto& m : s.reals) {
    m.p = modulus();
    if (rng.uniform() < 0.5) m.p = -m.p;
  }
  // Step 4: B, then C, N(0, 1) entries, in mode order (real modes, then pairs).
  for (auto& m : s.reals) m.b = rng.normal();
  for (auto& m : s.pairs) {
    m.b1 = rng.normal();
    m.b2 = rng.normal();
  }
  for (auto& m : s.reals) m.c = rng.normal();
  for (auto& m : s.pairs) {
    m.c1 = rng.normal();
    m.c2 = rng.normal();
  }
  // Step 5: unit H2 norm.
  const double h2 = s.h2_squared();
  if (!(h2 > 0.0) || !std::isfinite(h2))
    throw NumericalError(fmt::format("drawn system has H2 norm² {} (cannot normalise)", h2), "bank");
  s.scale_output(1.0 / std::sqrt(h2));
  return s;
}

}  // namespace

// ---------------------------------------------------------------- continuous-time systems (method=ct)

std::vector<cplx> ContinuousSystem::poles() const {
  std::vector<cplx> p;
  p.reserve(static_cast<std::size_t>(order()));
  for (const auto& m : reals) p.emplace_back(m.lambda, 0.0);
  for (const auto& m : pairs) {
    p.emplace_back(m.sigma, m.omega);
    p.emplace_back(m.sigma, -m.omega);
  }
  return p;
}

cplx ContinuousSystem::response(cplx s) const {
  // Real mode: c b / (s − λ). Pair block [[σ, ω], [−ω, σ]]: c^T (sI − A)^{-1} b
  // = ((s − σ) α + ω β) / ((s − σ)² + ω²), α = c1 b1 + c2 b2, β = c1 b2 − c2 b1.
  cplx g = 0.0;
  for (const auto& m : reals) g += m.c * m.b / (s - m.lambda);
  for (const auto& m : pairs) {
    const double alpha = m.c1 * m.b1 + m.c2 * m.b2, beta = m.c1 * m.b2 - m.c2 * m.b1;
    const cplx d = s - m.sigma;
    g += (d * alpha + m.omega * beta) / (d * d + m.omega * m.omega);
  }
  return g;
}

void ContinuousSystem::scale_output(double factor) {
  for (auto& m : reals) m.c *= factor;
  for (auto& m : pairs) {
    m.c1 *= factor;
    m.c2 *= factor;
  }
}

std::optional<double> bandwidth(const ContinuousSystem& sys) {
  if (sys.order() == 0) return std::nullopt;
  const double dc = std::abs(sys.response(0.0));
  if (!(dc > 0.0) || !std::isfinite(dc)) return std::nullopt;
  const double threshold = std::pow(10.0, -3.0 / 20.0) * dc;  // 70.79 %, as MATLAB's bandwidth()
  double smallest = std::numeric_limits<double>::infinity(), largest = 0.0;
  for (const auto& p : sys.poles()) {
    smallest = std::min(smallest, std::abs(p));
    largest = std::max(largest, std::abs(p));
  }
  if (!(smallest > 0.0) || !std::isfinite(largest)) return std::nullopt;
  const double lo = 1e-3 * smallest;
  const auto points =
      static_cast<long>(std::ceil(std::log10(1e3 * largest / lo) * bandwidth_grid_per_decade));
  auto gain = [&](double w) { return std::abs(sys.response(cplx(0.0, w))); };
  double below = 0.0;  // |G(i·below)| ≥ threshold (|G(0)| = dc)
  for (long k = 0; k <= points; ++k) {
    const double w = lo * std::pow(10.0, static_cast<double>(k) / bandwidth_grid_per_decade);
    if (gain(w) >= threshold) {
      below = w;
      continue;
    }
    double above = w;  // |G(i·above)| < threshold: bisect the bracket
    for (int it = 0; it < 200 && above - below > 1e-13 * above; ++it) {
      const double mid = 0.5 * (below + above);
      (gain(mid) >= threshold ? below : above) = mid;
    }
    return 0.5 * (below + above);
  }
  return std::nullopt;
}

double sampling_period(Sampling sampling, double bandwidth) {
  return sampling == Sampling::matlab ? 1.0 / (3.0 * 2.0 * std::numbers::pi * bandwidth)
                                      : 2.0 * std::numbers::pi / (3.0 * bandwidth);
}

System sample_zoh(const ContinuousSystem& c, double ts) {
  // Per mode the ZOH map is exact: real λ: p = e^{λT}, b_d = b (e^{λT} − 1)/λ; pair λ = σ + iω:
  // e^{A T} = e^{σT} [[cos ωT, sin ωT], [−sin ωT, cos ωT]] and ∫_0^T e^{A s} ds = [[P, Q], [−Q, P]]
  // with P + iQ = (e^{λT} − 1)/λ, so b_d = (P b1 + Q b2, −Q b1 + P b2); C is unchanged.
  System s;
  s.reals.reserve(c.reals.size());
  for (const auto& m : c.reals) {
    const double x = m.lambda * ts;
    s.reals.push_back({std::exp(x), m.b * std::expm1(x) / m.lambda, m.c});
  }
  s.pairs.reserve(c.pairs.size());
  for (const auto& m : c.pairs) {
    const double x = m.sigma * ts, theta = m.omega * ts, rho = std::exp(x);
    const double cos_t = std::cos(theta), sin_t = std::sin(theta), half = std::sin(theta / 2);
    // e^{λT} − 1 = (expm1(σT) cos ωT − 2 sin²(ωT/2)) + i e^{σT} sin ωT, accurate for small λT
    const cplx pq = cplx(std::expm1(x) * cos_t - 2.0 * half * half, rho * sin_t) / cplx(m.sigma, m.omega);
    System::PairMode d{};
    d.rho = rho;
    d.a = rho * cos_t;
    d.w = rho * sin_t;
    d.b1 = pq.real() * m.b1 + pq.imag() * m.b2;
    d.b2 = -pq.imag() * m.b1 + pq.real() * m.b2;
    d.c1 = m.c1;
    d.c2 = m.c2;
    if (d.w < 0.0) {  // fold the angle into [0, π]: the similarity diag(1, −1)
      d.w = -d.w;
      d.b2 = -d.b2;
      d.c2 = -d.c2;
    }
    d.theta = std::atan2(d.w, d.a);
    s.pairs.push_back(d);
  }
  return s;
}

ContinuousDraw draw_continuous(const Options& o, Random& rng) {
  // Step 1: the order (drawn once: the rejections below do not change its distribution).
  const int n = draw_order(o, rng);
  ContinuousDraw out;
  for (out.attempts = 1; out.attempts <= max_ct_attempts; ++out.attempts) {
    // Step 2: the poles, as rss: slot by slot, a real pole −e^{N(0,1)} with probability 0.6 (and
    // always for the last slot), otherwise a pair −e^{N(0,1)} ± 3i e^{N(0,1)} (σ first, then ω).
    ContinuousSystem& c = out.continuous;
    c.reals.clear();
    c.pairs.clear();
    for (int i = 0; i < n;) {
      if (i == n - 1 || rng.uniform() < 0.6) {
        c.reals.push_back({-std::exp(rng.normal()), 0.0, 0.0});
        i += 1;
      } else {
        const double sigma = -std::exp(rng.normal());
        const double omega = 3.0 * std::exp(rng.normal());
        c.pairs.push_back({sigma, omega, 0.0, 0.0, 0.0, 0.0});
        i += 2;
      }
    }
    // Step 3: B, then C, N(0, 1) entries in mode order (real modes, then pairs), D = 0.
    for (auto& m : c.reals) m.b = rng.normal();
    for (auto& m : c.pairs) {
      m.b1 = rng.normal();
      m.b2 = rng.normal();
    }
    for (auto& m : c.reals) m.c = rng.normal();
    for (auto& m : c.pairs) {
      m.c1 = rng.normal();
      m.c2 = rng.normal();
    }
    // Step 4: bandwidth, sampling at 3 times it, the radius condition.
    const auto bw = bandwidth(c);
    if (!bw) continue;
    out.bandwidth = *bw;
    out.ts = sampling_period(o.sampling, *bw);
    out.sampled = sample_zoh(c, out.ts);
    bool inside = true;
    for (const auto& m : out.sampled.reals) inside = inside && std::abs(m.p) < o.radius;
    for (const auto& m : out.sampled.pairs) inside = inside && std::hypot(m.a, m.w) < o.radius;
    if (!inside) continue;
    // Step 5: unit H2 norm of the sampled system (C of both scaled alike).
    const double h2 = out.sampled.h2_squared();
    if (!(h2 > 0.0) || !std::isfinite(h2)) continue;
    out.sampled.scale_output(1.0 / std::sqrt(h2));
    c.scale_output(1.0 / std::sqrt(h2));
    return out;
  }
  throw NumericalError(fmt::format("method=ct: none of {} continuous-time systems of order {} sampled at 3 times "
                                   "its bandwidth (sampling={}) had every pole inside radius {}; a larger radius, "
                                   "sampling=nominal or method=dt draws such banks",
                                   max_ct_attempts, n, o.sampling == Sampling::matlab ? "matlab" : "nominal",
                                   o.radius),
                       "bank");
}

System draw_system(const Options& o, Random& rng) {
  return o.method == Method::ct ? draw_continuous(o, rng).sampled : draw_dt(o, rng);
}

// ---------------------------------------------------------------- signals

double sample_variance(const Eigen::VectorXd& x) {
  if (x.size() == 0) return 0.0;
  const double mean = x.mean();
  return (x.array() - mean).square().sum() / static_cast<double>(x.size());
}

Index band_bins(Index samples, double band) {
  // Bin k has normalised frequency 2k/N (1 = Nyquist); keep 2k/N ≤ band. The relative
  // slack absorbs decimal band values that are not exact in binary (0.8·500/2 = 200).
  const double kmax = std::floor(band * static_cast<double>(samples) / 2.0 * (1.0 + 1e-12));
  return std::min<Index>(static_cast<Index>(kmax), samples / 2);
}

namespace {

Index largest_prime_factor(Index n) {
  Index largest = 1;
  for (Index p = 2; p * p <= n; ++p)
    while (n % p == 0) {
      largest = p;
      n /= p;
    }
  return n > 1 ? std::max(largest, n) : largest;
}

// The DFT X[k] = Σ_t x(t) e^{∓2πikt/N} (inverse: + and a factor 1/N), in place. Eigen's FFT
// (kissfft) costs O(N·p) for a prime factor p of N, so a length with a prime factor above 64
// goes through Bluestein's chirp-z algorithm instead: with c_m = e^{±iπm²/N},
// X[k] = conj(c_k) Σ_t x(t) conj(c_t) c_{k−t}, a circular convolution of power-of-two length.
// The choice depends on N only, so records stay reproducible.
void dft(std::vector<cplx>& x, bool inverse) {
  const Index N = static_cast<Index>(x.size());
  Eigen::FFT<double> fft;
  std::vector<cplx> out;
  if (largest_prime_factor(N) <= 64) {
    if (inverse) fft.inv(out, x);
    else fft.fwd(out, x);
    x.swap(out);
    return;
  }
  Index M = 1;
  while (M < 2 * N - 1) M *= 2;
  const double sign = inverse ? -1.0 : 1.0;
  std::vector<cplx> chirp(static_cast<std::size_t>(N));
  for (Index m = 0; m < N; ++m)  // m² mod 2N keeps the angle exact for large m
    chirp[static_cast<std::size_t>(m)] =
        std::polar(1.0, sign * std::numbers::pi * static_cast<double>((m * m) % (2 * N)) / static_cast<double>(N));
  std::vector<cplx> a(static_cast<std::size_t>(M), 0.0), b(static_cast<std::size_t>(M), 0.0), fa, fb;
  for (Index t = 0; t < N; ++t) a[static_cast<std::size_t>(t)] = x[static_cast<std::size_t>(t)] * std::conj(chirp[static_cast<std::size_t>(t)]);
  b[0] = chirp[0];
  for (Index m = 1; m < N; ++m) b[static_cast<std::size_t>(m)] = b[static_cast<std::size_t>(M - m)] = chirp[static_cast<std::size_t>(m)];
  fft.fwd(fa, a);
  fft.fwd(fb, b);
  for (std::size_t k = 0; k < fa.size(); ++k) fa[k] *= fb[k];
  fft.inv(out, fa);  // scaled by 1/M: the circular convolution itself
  const double scale = inverse ? 1.0 / static_cast<double>(N) : 1.0;
  for (Index k = 0; k < N; ++k)
    x[static_cast<std::size_t>(k)] = scale * std::conj(chirp[static_cast<std::size_t>(k)]) * out[static_cast<std::size_t>(k)];
}

}  // namespace

Eigen::VectorXd band_limit(const Eigen::VectorXd& w, double band) {
  const Index N = w.size();
  const Index kmax = band_bins(N, band);
  if (kmax < 1)
    throw NumericalError(fmt::format("band {} keeps no frequency bin of {} samples", band, N), "bank");
  std::vector<cplx> x(static_cast<std::size_t>(N));
  for (Index t = 0; t < N; ++t) x[static_cast<std::size_t>(t)] = cplx(w(t), 0.0);
  dft(x, false);
  // Zero DC and every bin k with kmax < k < N − kmax (bins above the band and their mirrors).
  x[0] = 0.0;
  for (Index k = kmax + 1; k < N - kmax; ++k) x[static_cast<std::size_t>(k)] = 0.0;
  dft(x, true);
  Eigen::VectorXd u(N);
  for (Index t = 0; t < N; ++t) u(t) = x[static_cast<std::size_t>(t)].real();
  u.array() -= u.mean();
  const double var = sample_variance(u);
  if (!(var > 0.0)) throw NumericalError("band-limited input has zero variance", "bank");
  u /= std::sqrt(var);
  return u;
}

Eigen::VectorXd draw_input(const Options& o, Random& rng) {
  Eigen::VectorXd w(o.samples);
  for (Index t = 0; t < o.samples; ++t) w(t) = rng.normal();
  return o.rgs ? band_limit(w, o.band) : w;
}

namespace {

// y = y0 + e, e white Gaussian of variance var(y0)/snr (the record's own noise stream).
template <class R>
void add_noise(const Options& o, std::uint64_t index, R& r) {
  const double var_y0 = sample_variance(r.y0);
  if (!(var_y0 > 0.0) || !std::isfinite(var_y0))
    throw NumericalError(fmt::format("record {}: the noiseless output has variance {}", index, var_y0), "bank");
  const double sigma = std::sqrt(var_y0 / o.snr);
  Random noise_rng(o.seed, index, Stream::noise);
  r.e.resize(o.samples);
  for (Index t = 0; t < o.samples; ++t) r.e(t) = sigma * noise_rng.normal();
  r.y = r.y0 + r.e;
}

}  // namespace

Record draw_record(const Options& o, std::uint64_t index) {
  Record r;
  Random system_rng(o.seed, index, Stream::system);
  r.system = draw_system(o, system_rng);
  Random input_rng(o.seed, index, Stream::input);
  r.u = draw_input(o, input_rng);
  r.y0 = r.system.simulate(r.u);
  add_noise(o, index, r);
  r.g = r.system.impulse_response(o.truth_length);
  return r;
}

SwitchRecord draw_switch_record(const Options& o, Index switch_at, std::uint64_t index) {
  if (switch_at < 1 || switch_at >= o.samples)
    throw std::invalid_argument(fmt::format("bank: the switch at sample {} is outside the record of {}", switch_at, o.samples));
  SwitchRecord r;
  Random system_rng(o.seed, index, Stream::system);
  r.first = draw_system(o, system_rng);
  System::PairMode pair{};
  pair.rho = 0.6 + 0.35 * system_rng.uniform();
  pair.theta = std::numbers::pi * (0.1 + 0.8 * system_rng.uniform());
  pair.a = pair.rho * std::cos(pair.theta);
  pair.w = pair.rho * std::sin(pair.theta);
  pair.b1 = system_rng.normal();
  pair.b2 = system_rng.normal();
  pair.c1 = system_rng.normal();
  pair.c2 = system_rng.normal();
  System added;
  added.pairs.push_back(pair);
  const double h2 = added.h2_squared();
  if (!(h2 > 0.0) || !std::isfinite(h2)) throw NumericalError(fmt::format("record {}: the added pair has H2 norm {}", index, h2), "bank");
  added.scale_output(1.0 / std::sqrt(h2));
  r.second = r.first;
  r.second.pairs.push_back(added.pairs.front());
  r.second.scale_output(1.0 / std::sqrt(r.second.h2_squared()));
  Random input_rng(o.seed, index, Stream::input);
  r.u = draw_input(o, input_rng);
  const Eigen::VectorXd a = r.first.simulate(r.u), b = r.second.simulate(r.u);
  r.y0 = b;
  r.y0.head(switch_at) = a.head(switch_at);
  add_noise(o, index, r);
  r.g1 = r.first.impulse_response(o.truth_length);
  r.g2 = r.second.impulse_response(o.truth_length);
  return r;
}

}  // namespace bayesid::bank
