// bank — random systems and signals; the algorithm is documented in system.hpp.
#include "system.hpp"

#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <cmath>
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

System draw_system(const Options& o, Random& rng) {
  // Step 1: the order.
  int n = o.order;
  if (o.min_order)
    n = *o.min_order + static_cast<int>(rng.below(static_cast<std::uint64_t>(o.order - *o.min_order + 1)));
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

Record draw_record(const Options& o, std::uint64_t index) {
  Record r;
  Random system_rng(o.seed, index, Stream::system);
  r.system = draw_system(o, system_rng);
  Random input_rng(o.seed, index, Stream::input);
  r.u = draw_input(o, input_rng);
  r.y0 = r.system.simulate(r.u);
  const double var_y0 = sample_variance(r.y0);
  if (!(var_y0 > 0.0) || !std::isfinite(var_y0))
    throw NumericalError(fmt::format("record {}: the noiseless output has variance {}", index, var_y0), "bank");
  const double sigma = std::sqrt(var_y0 / o.snr);
  Random noise_rng(o.seed, index, Stream::noise);
  r.e.resize(o.samples);
  for (Index t = 0; t < o.samples; ++t) r.e(t) = sigma * noise_rng.normal();
  r.y = r.y0 + r.e;
  r.g = r.system.impulse_response(o.truth_length);
  return r;
}

}  // namespace bayesid::bank
