// bank — random systems and signals for the `bank` dataset generator.
//
// This header and system.cpp hold everything the generator draws, so that the tests
// can compile them in directly and check the systems (poles, realisation) that the
// plugin's GeneratedData does not expose. Nothing here belongs to the SDK.
//
// ============================================================================
// How the bank draws record `index` (after the D1–D4 data banks of Chen, Ohlsson &
// Ljung 2012 and Chen, Andersen, Ljung, Chiuso & Pillonetto 2014, used in thesis §3.5
// and §4.4; D4 = the defaults):
//
// Random numbers. Three independent engines per record, one per stream s
// (0 = system, 1 = input, 2 = noise):
//     std::mt19937_64 engine(std::seed_seq{seed mod 2^32, seed div 2^32,
//                                          index mod 2^32, index div 2^32, s});
// (both std::seed_seq::generate and the mt19937_64 seeding from a seed sequence
// are specified exactly by the C++ standard). No std:: distribution is used (their
// output is implementation-defined); from each 64-bit output x:
//     uniform  U = (x >> 11) · 2^-53 ∈ [0, 1)
//     integer  in [0, m): x mod m, rejecting x ≥ 2^64 − (2^64 mod m) (unbiased)
//     normal   Box–Muller on two outputs: U1 = ((x1 >> 11) + 1) · 2^-53 ∈ (0, 1],
//              U2 = (x2 >> 11) · 2^-53, r = sqrt(−2 ln U1); the pair
//              r cos(2π U2), r sin(2π U2) is returned in that order.
// So a record depends on (seed, index) alone, the system does not depend on N,
// input or snr, and the input does not depend on snr. Records are bit-identical
// across standard libraries given the same libm (log, exp, expm1, sin, cos, pow,
// atan2, hypot, sqrt) and Eigen.
//
// System (stream 0), method=ct (the default; the D1–D4 procedure: "a 30th order random
// SISO continuous-time system is generated using rss, sampled at 3 times its bandwidth;
// if all poles of the discrete-time system are within the circle of radius 0.95 the
// system is used, otherwise it is rejected"). Draws in this order:
//  1. the order n: `order`, or uniform on {min_order, ..., order} when min_order is
//     given (one integer draw, once: rejections redraw steps 2–3 at the same order, so
//     the order stays uniform);
//  2. the continuous-time poles, as rss (MATLAB's rmodel, as python-control's rss
//     reproduces it): slot by slot while fewer than n poles are drawn, a real pole
//     λ = −e^{Z} with probability 0.6 (one uniform draw U < 0.6; the last free slot is
//     always real, without a draw), otherwise a conjugate pair σ ± iω with σ = −e^{Z},
//     ω = 3 e^{Z'} (Z, Z' i.i.d. N(0, 1), σ drawn first). rss also repeats the previous
//     pole with probability 0.05 and zeroes B, C entries with probability 0.2; both
//     make a SISO modal system non-minimal, so neither is done here (the order is n);
//  3. the real modal realisation A = blockdiag(λ, [[σ, ω], [−ω, σ]]) (reals first,
//     then pairs, in drawing order), B then C with i.i.d. N(0, 1) entries in mode order,
//     D = 0 (rss draws a random D half of the time; the FIR model has no g(0), so the
//     bank keeps the systems strictly proper);
//  4. the bandwidth ω_bw, as MATLAB's bandwidth(): the first frequency where
//     |G(iω)| < 10^{-3/20} |G(0)| (70.79 %), on a logarithmic grid of 400 points per
//     decade from 10^-3 min|λ| to 10^3 max|λ| (λ over the poles), refined by bisection
//     to 1e-13 relative; the sampling period Ts from `sampling`:
//         matlab (default): Ts = 1/(3·2π·ω_bw), what c2d(m, 1/f, 'zoh') gives with
//             f = 3·2π·bandwidth(m), i.e. the rad/s bandwidth taken as a frequency in Hz
//             (sampling angular frequency 12π² ω_bw ≈ 118 ω_bw); a first-order system
//             then has its pole at e^{−1/(6π·0.9976)} = 0.948, just inside 0.95 (so the
//             radius rule bites: about nine in ten 30th-order candidates are rejected),
//             and bank(systems=20, seed=1) gave fir(n=100, kernel=dc) | ml | eb mean
//             impulse-response fits 71.1 / 77.2 / 86.1 for N = 250 / 500 / 2500 against
//             thesis Table 3.1's EB 69.9 / 77.6 / 87.1 (sampling=nominal: 86.2 / 90.6 /
//             94.7; method=dt: 68.1 / 73.3 / 79.4), measured when ct was added;
//         nominal: Ts = 2π/(3 ω_bw), a sampling frequency of exactly 3 ω_bw (the
//             bandwidth at 2/3 of the Nyquist frequency);
//     then exact zero-order-hold sampling per mode: real z = e^{λTs},
//     b_d = b (e^{λTs} − 1)/λ; pair ρ = e^{σTs}, angle ωTs, A_d = ρ [[cos ωTs, sin ωTs],
//     [−sin ωTs, cos ωTs]], B_d = [[P, Q], [−Q, P]] B with P + iQ = (e^{(σ+iω)Ts} − 1)/(σ+iω);
//     C_d = C. An angle sin ωTs < 0 (aliased above π) is folded into [0, π] by the
//     similarity diag(1, −1) (b2, c2 change sign). The system is accepted when every
//     discrete pole has |z| < radius (|z| computed as for method=dt below); otherwise
//     steps 2–4 are redrawn from the same stream, as are systems with G(0) = 0 or no
//     grid point below the threshold (a no-crossing case), at most 10000 times (then a
//     NumericalError: only unreachable settings, e.g. order=1 with radius < 0.948 under
//     sampling=matlab, get there). min_radius must be 0 for ct (the discrete poles are
//     not drawn by modulus);
//  5. normalisation of the sampled system to unit H2 norm, as for method=dt (the
//     continuous C is scaled by the same factor).
//
// System (stream 0), method=dt (drss-like; the bank before `method` existed, unchanged
// bit for bit), draws in this order:
//  1. the order n: `order`, or uniform on {min_order, ..., order} when min_order
//     is given (one integer draw);
//  2. the pole layout, as drss: n uniform draws, each slot "complex" when U < 1/2;
//     with c complex slots there are ⌊c/2⌋ conjugate pairs and n − 2⌊c/2⌋ real poles;
//  3. per conjugate pair (in order): modulus ρ = r0 + (r1 − r0) U and angle
//     θ = π U' ∈ [0, π), the poles ρ e^{±iθ}; then per real pole: modulus ρ as
//     before and a sign (negative when U < 1/2). Here r0 = min_radius and
//     r1 = radius, so every pole satisfies min_radius ≤ |p| < radius strictly
//     (a modulus that rounds up to radius is replaced by the next double below,
//     and so is a pair's ρ while hypot(ρ cos θ, ρ sin θ) ≥ radius).
//     Uniform moduli are what drss gives (uniform magnitudes in [0, 1)) once the
//     systems with a pole outside the radius are rejected;
//  4. the realisation is drss's modal form: A = blockdiag(p_j for real poles,
//     [[ρ cos θ, ρ sin θ], [−ρ sin θ, ρ cos θ]] for pairs), B and C with i.i.d.
//     N(0, 1) entries (B first, then C, block by block), D = 0. Unlike drss, no
//     entries of B, C are zeroed, so no mode is uncontrollable or unobservable and the
//     order is really n; zeros are wherever the random B, C put them;
//  5. normalisation: C is scaled so that the H2 norm is one, Σ_{k≥1} g(k)² = 1,
//     computed in closed form from the modal residues r_i at the poles p_i,
//     ‖G‖² = Σ_{i,j} r_i conj(r_j) / (1 − p_i conj(p_j)). With a white unit input
//     the noiseless output then has unit variance.
// Either way the discrete system is strictly proper, G(q) = C (qI − A)^{-1} B, g(0) = 0
// (the FIR model estimates g(1..n) without a direct term), in real modal form: A is
// block-diagonal with scaled rotations (a normal matrix, ‖A^k‖ = max|p|^k), so
// simulating x(t+1) = A x(t) + B u(t), y0(t) = C x(t) from x(0) = 0 is numerically
// sound at any order and radius — unlike the direct-form polynomial recursion of a
// 30th-order system with poles near 0.95. The truth g(1..L) is the impulse response
// of this same realisation (C A^{k−1} B, k = 1..L).
//
// Input (stream 1): w(t) i.i.d. N(0, 1), t = 0..N−1.
//   white: u = w (unit variance in distribution, not rescaled);
//   rgs:   as MATLAB idinput(N, 'rgs', [0 band]): the DFT of w keeps the bins
//          k = 1..⌊band·N/2⌋ and their mirrors N − k, that is normalised frequency
//          2k/N ≤ band (1 = Nyquist); every other bin, DC included, is set to 0;
//          the inverse DFT (real part) is scaled to mean 0 and variance exactly 1.
//          (DFTs by Eigen's FFT, or Bluestein's algorithm over it when N has a prime
//          factor above 64, so that any N costs O(N log N).)
// Noise (stream 2): e(t) = σ w'(t), w' i.i.d. N(0, 1), σ² = var(y0)/snr, where
// var(x) = (1/N) Σ (x(t) − x̄)² is the sample variance of this record's noiseless
// output: the SNR var(y0)/σ² is exactly snr, as in the data banks.
// The record is u, y = y0 + e (N rows) and the truth g(1..truth_length).
// ============================================================================
#pragma once

#include <Eigen/Core>
#include <complex>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

namespace bayesid::bank {

/// The random streams of one record.
enum class Stream : std::uint32_t { system = 0, input = 1, noise = 2 };

/// A documented, library-independent random source over std::mt19937_64.
class Random {
 public:
  Random(std::uint64_t seed, std::uint64_t index, Stream stream);
  /// One raw 64-bit engine output.
  std::uint64_t bits() { return engine_(); }
  /// (x >> 11) · 2^-53 ∈ [0, 1).
  double uniform();
  /// Uniform on {0, ..., m − 1} (m ≥ 1), by rejection (unbiased).
  std::uint64_t below(std::uint64_t m);
  /// Standard normal by Box–Muller (pairs; the sine half is returned next).
  double normal();

 private:
  std::mt19937_64 engine_;
  std::optional<double> spare_;
};

/// How the systems are drawn: ct = sampled random continuous-time systems (the D1–D4
/// procedure), dt = drss-like discrete-time poles (the bank before method existed).
enum class Method { ct, dt };

/// method=ct: the sampling period from the bandwidth ω_bw (rad per unit time) of the continuous
/// system. matlab: Ts = 1/(3·2π·ω_bw), what c2d(m, 1/f, 'zoh') gives with f = 3·2π·bandwidth(m)
/// (ω_bw used as if in Hz); nominal: Ts = 2π/(3 ω_bw), a sampling frequency of exactly 3 ω_bw.
enum class Sampling { matlab, nominal };

/// The sampling period of `sampling` for bandwidth ω_bw.
[[nodiscard]] double sampling_period(Sampling sampling, double bandwidth);

/// What determines the distribution of the systems and signals.
struct Options {
  Method method = Method::ct;
  Sampling sampling = Sampling::matlab;
  Eigen::Index samples = 500;
  int order = 30;
  std::optional<int> min_order;
  double radius = 0.95;
  double min_radius = 0.0;
  bool rgs = true;
  double band = 0.8;
  double snr = 1.0;
  Eigen::Index truth_length = 100;
  std::uint64_t seed = 1;
};

/// A strictly proper system in real modal form: real poles first, then conjugate pairs.
struct System {
  struct RealMode {
    double p, b, c;
  };
  struct PairMode {
    double rho, theta;      ///< poles ρ e^{±iθ}
    double a, w;            ///< a = ρ cos θ, w = ρ sin θ: block [[a, w], [−w, a]]
    double b1, b2, c1, c2;  ///< B and C entries of the block
  };
  std::vector<RealMode> reals;
  std::vector<PairMode> pairs;

  [[nodiscard]] int order() const noexcept { return static_cast<int>(reals.size() + 2 * pairs.size()); }
  /// Every pole (n of them, conjugates included).
  [[nodiscard]] std::vector<std::complex<double>> poles() const;
  /// The residues r_i of G(z) = Σ_i r_i / (z − p_i), in the order of poles().
  [[nodiscard]] std::vector<std::complex<double>> residues() const;
  /// ‖G‖²_H2 = Σ_{k≥1} g(k)², in closed form from poles and residues.
  [[nodiscard]] double h2_squared() const;
  /// Multiply C by `factor`.
  void scale_output(double factor);
  /// y0(t) = Σ_{k≥1} g(k) u(t − k), zero initial state (same length as u).
  [[nodiscard]] Eigen::VectorXd simulate(const Eigen::VectorXd& u) const;
  /// g(1..length) = C A^{k−1} B, from simulate() of a unit impulse.
  [[nodiscard]] Eigen::VectorXd impulse_response(Eigen::Index length) const;
};

/// A strictly proper continuous-time system in real modal form (method=ct, before sampling):
/// ẋ = A x + B u, y = C x, A = blockdiag(λ for real modes, [[σ, ω], [−ω, σ]] for pairs).
struct ContinuousSystem {
  struct RealMode {
    double lambda, b, c;  ///< pole λ < 0
  };
  struct PairMode {
    double sigma, omega;    ///< poles σ ± iω, σ < 0 < ω: block [[σ, ω], [−ω, σ]]
    double b1, b2, c1, c2;  ///< B and C entries of the block
  };
  std::vector<RealMode> reals;
  std::vector<PairMode> pairs;

  [[nodiscard]] int order() const noexcept { return static_cast<int>(reals.size() + 2 * pairs.size()); }
  /// Every pole (conjugates included), real modes first, as System::poles().
  [[nodiscard]] std::vector<std::complex<double>> poles() const;
  /// G(s) = C (sI − A)^{-1} B at a complex s.
  [[nodiscard]] std::complex<double> response(std::complex<double> s) const;
  /// Multiply C by `factor`.
  void scale_output(double factor);
};

/// MATLAB's bandwidth(): the first frequency ω > 0 (rad per unit time) where |G(iω)| drops below
/// 10^(−3/20) |G(0)|, found on a logarithmic grid (bandwidth_grid_per_decade points per decade,
/// from 10^-3 min|λ| to 10^3 max|λ| over the poles λ) and refined by bisection to 1e-13 relative.
/// Empty when G(0) is 0 or not finite, or when no grid point lies below the threshold.
[[nodiscard]] std::optional<double> bandwidth(const ContinuousSystem& system);
inline constexpr int bandwidth_grid_per_decade = 400;

/// Zero-order-hold sampling with period ts: per mode, A_d = e^{A ts}, B_d = ∫_0^ts e^{A s} ds B,
/// C_d = C (exact, in closed form). Pair angles ω ts are folded into [0, π] (the block's
/// second state changes sign when they are folded), so System's invariants hold.
[[nodiscard]] System sample_zoh(const ContinuousSystem& system, double ts);

/// The most continuous-time systems drawn for one record (method=ct) before giving up.
inline constexpr int max_ct_attempts = 10000;

/// What method=ct draws for one record: the continuous system (C scaled by the same factor
/// as the sampled one, so that `sampled` is exactly sample_zoh(continuous, ts)), the sampling
/// period ts = 2π/(3 ω_bw) with ω_bw = bandwidth(continuous), and how many continuous systems
/// were drawn (the last one accepted).
struct ContinuousDraw {
  ContinuousSystem continuous;
  double bandwidth = 0.0;
  double ts = 0.0;
  System sampled;
  int attempts = 0;
};
/// Steps 1–5 of method=ct (header comment).
[[nodiscard]] ContinuousDraw draw_continuous(const Options& options, Random& rng);

/// The (normalised) system of a record: steps 1–5 of `options.method`.
[[nodiscard]] System draw_system(const Options& options, Random& rng);
/// The input of a record (stream 1).
[[nodiscard]] Eigen::VectorXd draw_input(const Options& options, Random& rng);
/// The band-limited Gaussian input of idinput(N, 'rgs', [0 band]) from white noise w.
[[nodiscard]] Eigen::VectorXd band_limit(const Eigen::VectorXd& w, double band);
/// The highest kept DFT bin of an rgs input: ⌊band·N/2⌋ (up to decimal rounding of band).
[[nodiscard]] Eigen::Index band_bins(Eigen::Index samples, double band);
/// (1/N) Σ (x(t) − x̄)².
[[nodiscard]] double sample_variance(const Eigen::VectorXd& x);

/// Everything the bank draws for one record.
struct Record {
  System system;
  Eigen::VectorXd u, y0, e, y, g;
};

/// Record `index`: a function of (options, index) only.
[[nodiscard]] Record draw_record(const Options& options, std::uint64_t index);

/// The time-varying record of thesis §4.4 (the `tvbank` generator): samples 1..switch_at
/// from `first` (draw_system of `options`, as bank's record `index`), the rest from
/// `second` = first plus one conjugate pair of poles (two added poles and, the pair's
/// residue being non-zero, two added zeros: a real order change, no pole–zero
/// cancellation), drawn after the system from the same stream: modulus ρ = 0.6 + 0.35 U,
/// angle θ = π (0.1 + 0.8 U'), B and C entries N(0, 1) (b1, b2, c1, c2 in that order); the
/// pair is scaled to unit H2 norm (as large as the first system: a visible change of
/// the frequency response), then `second` is renormalised to unit H2 norm. Both are
/// simulated over the whole input from rest (the second keeps the first's modes, so the
/// switch is a change of the output map at t = switch_at, no transient restart). The
/// noise σ² = var(y0)/snr over the whole record (stream 2), as draw_record. g1, g2: the
/// impulse responses g(1..truth_length) of the two systems (in force from sample 1 and
/// from sample switch_at + 1).
struct SwitchRecord {
  System first, second;
  Eigen::VectorXd u, y0, e, y, g1, g2;
};
[[nodiscard]] SwitchRecord draw_switch_record(const Options& options, Eigen::Index switch_at, std::uint64_t index);

}  // namespace bayesid::bank
