// bayesid — MCMC numerics (see bayesid/mcmc.hpp for the references).
//
// Adaptive Metropolis covariance (thesis eq. 3.15, Haario et al. 2001). Haario's
// recursion for the proposal covariance is
//
//     Π_{t+1} = (t−1)/t · Π_t + s_d/t · (t x̄_{t−1} x̄_{t−1}ᵀ − (t+1) x̄_t x̄_tᵀ + x_t x_tᵀ + ε I),
//
// (the thesis prints it with the x̄ terms garbled), and for a constant s_d it is exactly
// Π_t = s_d (C_t + ε I) with C_t the sample covariance of x_1..x_t. RunningMoments keeps
// x̄_t and C_t by the numerically stable Welford form of the same recursion,
//
//     x̄_t = x̄_{t−1} + (x_t − x̄_{t−1})/t,
//     C_t = (t−2)/(t−1) C_{t−1} + (x_t − x̄_{t−1})(x_t − x̄_{t−1})ᵀ / t,
//
// and adaptive_covariance() applies s_d and ε when a proposal is drawn, so that s_d can
// be tuned toward the target acceptance (thesis §3.3) without restarting the recursion.
//
// Raftery–Lewis (1992). The chain is reduced to Z_t = 1{x_t ≤ û_q}; thinned by k, Z is
// close to a two-state Markov chain with P(0→1) = α, P(1→0) = β. Its m-step transition
// probabilities approach the stationary law at rate |1−α−β|^m, giving the burn-in m*,
// and the variance of the mean of Z (a proportion) gives n*, the draws for ±r accuracy
// with probability s. k is the smallest thinning for which BIC prefers the first-order
// chain to a second-order one (the G² test of the 2×2×2 table, 2 degrees of freedom).
// "Applied twice" (thesis §3.5): a pilot of N_min transitions gives (M₁, N₁); the chain
// is run to M₁ + N₁, Raftery–Lewis on that run gives (M₂, N₂), and the chain is extended
// when M₂ + N₂ is longer.
#include "bayesid/mcmc.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <complex>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <unsupported/Eigen/FFT>

#include "bayesid/error.hpp"

namespace bayesid {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// ------------------------------------------------------------------ RunningMoments, SamplerState

void RunningMoments::add(const VectorXd& x) {
  if (count == 0) {
    mean = x;
    covariance = MatrixXd::Zero(x.size(), x.size());
    count = 1;
    return;
  }
  ++count;
  const double t = static_cast<double>(count);
  const VectorXd d = x - mean;
  mean += d / t;
  covariance = ((t - 2) / (t - 1)) * covariance + (d * d.transpose()) / t;
}

namespace {
nlohmann::json vector_json(const VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }
nlohmann::json matrix_json(const MatrixXd& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (Index i = 0; i < m.rows(); ++i) rows.push_back(vector_json(m.row(i).transpose()));
  return rows;
}
VectorXd json_vector(const nlohmann::json& j, const char* what) {
  if (!j.is_array()) throw DataError(fmt::format("sampler state: '{}' is not an array", what));
  VectorXd v(static_cast<Index>(j.size()));
  for (std::size_t i = 0; i < j.size(); ++i) {
    if (!j[i].is_number()) throw DataError(fmt::format("sampler state: '{}' holds a non-number", what));
    v(static_cast<Index>(i)) = j[i].get<double>();
  }
  return v;
}
MatrixXd json_matrix(const nlohmann::json& j, const char* what) {
  if (!j.is_array()) throw DataError(fmt::format("sampler state: '{}' is not an array", what));
  MatrixXd m(static_cast<Index>(j.size()), j.empty() ? 0 : static_cast<Index>(j[0].size()));
  for (std::size_t i = 0; i < j.size(); ++i) {
    const VectorXd row = json_vector(j[i], what);
    if (row.size() != m.cols()) throw DataError(fmt::format("sampler state: '{}' is ragged", what));
    m.row(static_cast<Index>(i)) = row.transpose();
  }
  return m;
}
}  // namespace

nlohmann::json SamplerState::to_json() const {
  std::ostringstream engine;
  engine << rng;
  return {{"x", vector_json(x)},
          {"log_density", log_density},
          {"proposal", matrix_json(proposal)},
          {"log_scale", log_scale},
          {"moments", {{"count", moments.count}, {"mean", vector_json(moments.mean)},
                       {"covariance", matrix_json(moments.covariance)}}},
          {"steps", steps},
          {"accepted", accepted},
          {"rng", engine.str()},
          {"extra", extra}};
}

SamplerState SamplerState::from_json(const nlohmann::json& j) {
  try {
    SamplerState s;
    s.x = json_vector(j.at("x"), "x");
    s.log_density = j.at("log_density").get<double>();
    s.proposal = json_matrix(j.at("proposal"), "proposal");
    s.log_scale = j.at("log_scale").get<double>();
    const auto& m = j.at("moments");
    s.moments.count = m.at("count").get<long>();
    s.moments.mean = json_vector(m.at("mean"), "moments.mean");
    s.moments.covariance = json_matrix(m.at("covariance"), "moments.covariance");
    s.steps = j.at("steps").get<long>();
    s.accepted = j.at("accepted").get<long>();
    std::istringstream engine(j.at("rng").get<std::string>());
    engine >> s.rng;
    if (engine.fail()) throw DataError("sampler state: 'rng' is not a saved mt19937_64 engine");
    s.extra = j.value("extra", nlohmann::json::object());
    if (s.proposal.rows() != s.x.size() || s.proposal.cols() != s.x.size())
      throw DataError("sampler state: 'proposal' does not match the dimension of 'x'");
    return s;
  } catch (const nlohmann::json::exception& e) {
    throw DataError(fmt::format("sampler state: {}", e.what()));
  }
}

namespace mcmc {

// ------------------------------------------------------------------ diagnostics

namespace {
// The chain centred at its first value and divided by its largest deviation from it: the
// diagnostics below are affine invariant, and draws of magnitude 1e200 (a scale
// hyperparameter sampled in natural coordinates over a wide box) would overflow their
// squares. A constant chain stays 0.
VectorXd standardised(const Eigen::Ref<const VectorXd>& chain, double centre, double spread) {
  if (!(spread > 0) || !std::isfinite(spread)) return VectorXd::Zero(chain.size());
  return (chain.array() - centre) / spread;
}
double spread_about(const Eigen::Ref<const VectorXd>& chain, double centre) {
  return chain.size() == 0 ? 0.0 : (chain.array() - centre).abs().maxCoeff();
}
}  // namespace

VectorXd autocorrelation(const Eigen::Ref<const VectorXd>& raw) {
  const Index n = raw.size();
  if (n == 0) return VectorXd();
  const VectorXd chain = standardised(raw, raw(0), spread_about(raw, raw(0)));
  const double mean = chain.mean();
  Index size = 1;
  while (size < 2 * n) size *= 2;
  std::vector<double> padded(static_cast<std::size_t>(size), 0.0);
  for (Index i = 0; i < n; ++i) padded[static_cast<std::size_t>(i)] = chain(i) - mean;
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> spectrum;
  fft.fwd(spectrum, padded);
  for (auto& c : spectrum) c = std::complex<double>(std::norm(c), 0.0);
  std::vector<double> acov;
  fft.inv(acov, spectrum);
  VectorXd rho(n);
  const double c0 = acov[0];
  if (!(c0 > 0)) {
    rho.setZero();
    rho(0) = 1;
    return rho;
  }
  for (Index k = 0; k < n; ++k) rho(k) = acov[static_cast<std::size_t>(k)] / c0;
  return rho;
}

double ess_monotone(const Eigen::Ref<const VectorXd>& chain) {
  const Index n = chain.size();
  if (n <= 1) return static_cast<double>(n);
  if ((chain.array() == chain(0)).all()) return 1.0;
  const VectorXd rho = autocorrelation(chain);
  // Geyer's initial positive sequence, made monotone.
  double sum = 0.0, previous = std::numeric_limits<double>::infinity();
  for (Index m = 0; 2 * m + 1 < n; ++m) {
    double gamma = rho(2 * m) + rho(2 * m + 1);
    if (!(gamma > 0)) break;
    gamma = std::min(gamma, previous);
    previous = gamma;
    sum += gamma;
  }
  const double N = static_cast<double>(n);
  const double tau = std::max(-1.0 + 2.0 * sum, 1.0 / std::log10(N));
  return N / tau;
}

double ess_batch_means(const Eigen::Ref<const VectorXd>& chain) {
  const Index n = chain.size();
  if (n < 4) return static_cast<double>(n);
  if ((chain.array() == chain(0)).all()) return 1.0;
  const Index batches = static_cast<Index>(std::floor(std::sqrt(static_cast<double>(n))));
  const Index size = n / batches;
  const Index used = batches * size;
  const VectorXd x = standardised(chain.head(used), chain(0), spread_about(chain.head(used), chain(0)));
  const double mean = x.mean();
  const double s2 = (x.array() - mean).square().sum() / static_cast<double>(used - 1);
  double b2 = 0.0;
  for (Index b = 0; b < batches; ++b) {
    const double m = x.segment(b * size, size).mean();
    b2 += (m - mean) * (m - mean);
  }
  b2 /= static_cast<double>(batches - 1);
  if (!(b2 > 0)) return static_cast<double>(used);
  return std::min(static_cast<double>(used) * s2 / (static_cast<double>(size) * b2),
                  static_cast<double>(used) * std::log10(static_cast<double>(used)));
}

double split_rhat(const std::vector<VectorXd>& chains) {
  if (chains.size() < 2) throw std::invalid_argument("split_rhat needs at least two chains");
  Index shortest = chains.front().size();
  for (const auto& c : chains) shortest = std::min(shortest, c.size());
  const Index n = shortest / 2;
  if (n < 2) return std::numeric_limits<double>::quiet_NaN();
  // One centre and spread for every chain (R̂ compares them), as the ESS's.
  const double centre = chains.front()(0);
  double spread = 0.0;
  for (const auto& c : chains) spread = std::max(spread, spread_about(c.head(2 * n), centre));
  std::vector<VectorXd> halves;
  for (const auto& c : chains) {
    halves.emplace_back(standardised(c.segment(0, n), centre, spread));
    halves.emplace_back(standardised(c.segment(n, n), centre, spread));
  }
  const double m = static_cast<double>(halves.size()), N = static_cast<double>(n);
  VectorXd means(static_cast<Index>(halves.size())), vars(static_cast<Index>(halves.size()));
  for (std::size_t j = 0; j < halves.size(); ++j) {
    means(static_cast<Index>(j)) = halves[j].mean();
    vars(static_cast<Index>(j)) = (halves[j].array() - halves[j].mean()).square().sum() / (N - 1);
  }
  const double B = N * (means.array() - means.mean()).square().sum() / (m - 1);
  const double W = vars.mean();
  if (!(W > 0)) return std::numeric_limits<double>::quiet_NaN();
  return std::sqrt(((N - 1) / N * W + B / N) / W);
}

namespace {
double normal_quantile(double p) { return boost::math::quantile(boost::math::normal_distribution<double>(), p); }
}  // namespace

long raftery_lewis_minimum(const RafteryLewisOptions& o) {
  const double phi = normal_quantile(0.5 * (1 + o.s));
  return static_cast<long>(std::ceil(phi * phi * o.q * (1 - o.q) / (o.r * o.r)));
}

RafteryLewis raftery_lewis(const Eigen::Ref<const VectorXd>& chain, const RafteryLewisOptions& o) {
  if (!(o.q > 0 && o.q < 1 && o.r > 0 && o.r < std::min(o.q, 1 - o.q) + 1 && o.s > 0 && o.s < 1 && o.epsilon > 0))
    throw std::invalid_argument("Raftery–Lewis: need 0 < q < 1, r > 0, 0 < s < 1, epsilon > 0");
  RafteryLewis out;
  out.minimum = raftery_lewis_minimum(o);
  const Index n = chain.size();
  out.enough = n >= out.minimum;
  if (n < 3) {
    out.burn_in = 0;
    out.draws = out.minimum;
    out.dependence = 1;
    out.enough = false;
    return out;
  }
  // û_q: the empirical q-quantile (order statistic ⌈qN⌉).
  std::vector<double> sorted(chain.data(), chain.data() + n);
  const auto at = static_cast<std::size_t>(std::max<Index>(0, static_cast<Index>(std::ceil(o.q * static_cast<double>(n))) - 1));
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(at), sorted.end());
  const double cut = sorted[at];
  std::vector<int> z(static_cast<std::size_t>(n));
  for (Index i = 0; i < n; ++i) z[static_cast<std::size_t>(i)] = chain(i) <= cut ? 1 : 0;

  const auto thinned = [&](long k) {
    std::vector<int> t;
    for (std::size_t i = 0; i < z.size(); i += static_cast<std::size_t>(k)) t.push_back(z[i]);
    return t;
  };
  // The smallest k at which BIC prefers first- to second-order Markov (G² on 2×2×2).
  long k = 1;
  std::vector<int> zk = z;
  for (;; ++k) {
    zk = thinned(k);
    if (zk.size() < 4) break;
    double count[2][2][2] = {};
    for (std::size_t t = 2; t < zk.size(); ++t) count[zk[t - 2]][zk[t - 1]][zk[t]] += 1;
    double g2 = 0.0;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j)
        for (int l = 0; l < 2; ++l) {
          const double nij = count[i][j][0] + count[i][j][1];
          const double njl = count[0][j][l] + count[1][j][l];
          const double nj = count[0][j][0] + count[0][j][1] + count[1][j][0] + count[1][j][1];
          const double fitted = nj > 0 ? nij * njl / nj : 0.0;
          if (count[i][j][l] > 0 && fitted > 0) g2 += 2 * count[i][j][l] * std::log(count[i][j][l] / fitted);
        }
    const double bic = g2 - 2 * std::log(static_cast<double>(zk.size()) - 2);
    if (bic < 0) break;
    if (static_cast<std::size_t>(k) * 8 > z.size()) break;  // no thinning left to try
  }
  out.thin = k;
  double t01 = 0, t00 = 0, t10 = 0, t11 = 0;
  for (std::size_t t = 1; t < zk.size(); ++t) {
    if (zk[t - 1] == 0) (zk[t] ? t01 : t00) += 1;
    else (zk[t] ? t11 : t10) += 1;
  }
  const double alpha = t00 + t01 > 0 ? t01 / (t00 + t01) : 0.0;
  const double beta = t10 + t11 > 0 ? t10 / (t10 + t11) : 0.0;
  if (!(alpha > 0 && beta > 0)) {
    // Z never switched: the chain has not crossed its own quantile; nothing to estimate from.
    out.burn_in = n;
    out.draws = std::max<long>(out.minimum, 10 * static_cast<long>(n));
    out.dependence = static_cast<double>(out.burn_in + out.draws) / static_cast<double>(out.minimum);
    out.enough = false;
    return out;
  }
  const double phi = normal_quantile(0.5 * (1 + o.s));
  const double rate = std::abs(1 - alpha - beta);
  const double mstar =
      rate > 0 && rate < 1 ? std::max(1.0, std::ceil(std::log(o.epsilon * (alpha + beta) / std::max(alpha, beta)) / std::log(rate)))
                           : 1.0;
  const double nstar =
      std::ceil((2 - alpha - beta) * alpha * beta / std::pow(alpha + beta, 3) * (phi / o.r) * (phi / o.r));
  out.burn_in = static_cast<long>(mstar) * k;
  out.draws = static_cast<long>(nstar) * k;
  out.dependence = static_cast<double>(out.burn_in + out.draws) / static_cast<double>(out.minimum);
  return out;
}

// ------------------------------------------------------------------ proposals

MatrixXd hessian(const std::function<double(const VectorXd&)>& f, const VectorXd& x, const VectorXd& lower,
                 const VectorXd& upper, double h) {
  const Index d = x.size();
  VectorXd step(d), centre = x;
  for (Index j = 0; j < d; ++j) {
    double s = h * std::max(1.0, std::abs(x(j)));
    const double width = upper(j) - lower(j);
    if (std::isfinite(width)) s = std::min(s, width / 4);
    step(j) = s;
    // Move the centre inward so that x ± 2s stays in the box.
    centre(j) = std::clamp(x(j), lower(j) + 2 * s, upper(j) - 2 * s);
  }
  const double f0 = f(centre);
  MatrixXd H(d, d);
  for (Index j = 0; j < d; ++j) {
    VectorXd p = centre, m = centre;
    p(j) += step(j);
    m(j) -= step(j);
    H(j, j) = (f(p) - 2 * f0 + f(m)) / (step(j) * step(j));
    for (Index k = 0; k < j; ++k) {
      VectorXd pp = centre, pm = centre, mp = centre, mm = centre;
      pp(j) += step(j), pp(k) += step(k);
      pm(j) += step(j), pm(k) -= step(k);
      mp(j) -= step(j), mp(k) += step(k);
      mm(j) -= step(j), mm(k) -= step(k);
      H(j, k) = H(k, j) = (f(pp) - f(pm) - f(mp) + f(mm)) / (4 * step(j) * step(k));
    }
  }
  return H;
}

namespace {
MatrixXd box_diagonal(const Target& t, const VectorXd& x) {
  VectorXd var(t.dim);
  for (Index j = 0; j < t.dim; ++j) {
    const double width = t.upper(j) - t.lower(j);
    const double sd = std::isfinite(width) && width > 0 ? width / 10 : std::max(1.0, std::abs(x(j))) / 10;
    var(j) = sd * sd;
  }
  return var.asDiagonal();
}
}  // namespace

MatrixXd initial_proposal(const Target& target, const VectorXd& x, std::string* note) {
  const auto say = [&](const char* what) {
    if (note) *note = what;
  };
  if (target.covariance && target.covariance->rows() == target.dim && target.covariance->cols() == target.dim &&
      target.covariance->allFinite()) {
    say("given");
    return *target.covariance;
  }
  const VectorXd at = target.mode && target.mode->size() == target.dim && inside(target, *target.mode) ? *target.mode : x;
  const auto minus_log_p = [&](const VectorXd& y) {
    const double v = inside(target, y) ? target.log_density(y) : -HUGE_VAL;
    return -v;
  };
  const MatrixXd H = hessian(minus_log_p, at, target.lower, target.upper);
  if (H.allFinite()) {
    Eigen::SelfAdjointEigenSolver<MatrixXd> eig(0.5 * (H + H.transpose()));
    if (eig.info() == Eigen::Success && eig.eigenvalues().minCoeff() > 0) {
      say("hessian");
      // Π₀ = H⁻¹ from the eigen-decomposition already at hand (V Λ⁻¹ Vᵀ).
      return eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
    }
  }
  say("box");
  return box_diagonal(target, at);
}

SamplerState start_state(const Target& target, const VectorXd& x0, std::uint64_t seed, double scale) {
  SamplerState s;
  s.x = x0;
  s.log_density = target.log_density(x0);
  std::string note;
  s.proposal = initial_proposal(target, x0, &note);
  s.log_scale = std::log(scale);
  s.rng.seed(seed);
  s.extra["proposal_from"] = note;
  return s;
}

MatrixXd adaptive_covariance(const RunningMoments& moments, double scale, double epsilon) {
  const Index d = moments.mean.size();
  return scale * (moments.covariance + epsilon * MatrixXd::Identity(d, d));
}

MatrixXd proposal_factor(const MatrixXd& covariance) {
  const Index d = covariance.rows();
  if (!covariance.allFinite())
    throw NumericalError("the proposal covariance is not finite (the chain's spread overflowed a double: sample scale "
                         "hyperparameters in log coordinates, or give them a smaller box)",
                         "sampler");
  const MatrixXd sym = 0.5 * (covariance + covariance.transpose());
  const double trace = std::max(sym.trace(), std::numeric_limits<double>::min());
  if (!std::isfinite(trace))
    throw NumericalError("the proposal covariance's trace overflows a double (sample scale hyperparameters in log "
                         "coordinates, or give them a smaller box)",
                         "sampler");
  for (double jitter = 0.0; jitter <= 1e-6 * trace; jitter = jitter == 0 ? 1e-14 * trace : jitter * 10) {
    Eigen::LLT<MatrixXd> llt(sym + jitter * MatrixXd::Identity(d, d));
    if (llt.info() == Eigen::Success && llt.matrixL().toDenseMatrix().allFinite()) return llt.matrixL();
  }
  throw NumericalError("the proposal covariance is not positive definite (even with jitter)", "sampler");
}

bool inside(const Target& target, const VectorXd& x) noexcept {
  for (Index j = 0; j < x.size(); ++j)
    if (!(x(j) >= target.lower(j) && x(j) <= target.upper(j))) return false;
  return true;
}

bool metropolis_step(const Target& target, SamplerState& state, const MatrixXd& factor) {
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  VectorXd z(target.dim);
  for (Index j = 0; j < target.dim; ++j) z(j) = normal(state.rng);
  const double u = uniform(state.rng);
  ++state.steps;
  const VectorXd y = state.x + factor.triangularView<Eigen::Lower>() * z;
  if (!inside(target, y)) return false;
  const double lq = target.log_density(y);
  if (!std::isfinite(lq) || !(std::log(u) < lq - state.log_density)) return false;
  state.x = y;
  state.log_density = lq;
  ++state.accepted;
  return true;
}

// ------------------------------------------------------------------ coordinates and priors

namespace {
bool is_log(const Target& t, Index j) { return !t.log.empty() && t.log[static_cast<std::size_t>(j)]; }
}  // namespace

VectorXd to_natural(const Target& target, const VectorXd& z) {
  VectorXd x = z;
  for (Index j = 0; j < z.size(); ++j)
    if (is_log(target, j)) x(j) = std::exp(z(j));
  return x;
}

VectorXd to_sampling(const Target& target, const VectorXd& x) {
  VectorXd z = x;
  for (Index j = 0; j < x.size(); ++j)
    if (is_log(target, j)) z(j) = x(j) > 0 ? std::log(x(j)) : -HUGE_VAL;
  return z;
}

Target sampling_target(const Target& target, const VectorXd& x0) {
  if (target.dim < 1 || target.lower.size() != target.dim || target.upper.size() != target.dim || !target.log_density)
    throw NumericalError(fmt::format("the target is malformed (dim {}, box of sizes {} and {})", target.dim,
                                     target.lower.size(), target.upper.size()),
                         "sampler");
  if (!target.log.empty() && static_cast<Index>(target.log.size()) != target.dim)
    throw NumericalError("the target's log flags do not match its dimension", "sampler");
  Target s = target;
  if (s.names.size() != static_cast<std::size_t>(s.dim)) {
    s.names.clear();
    for (Index j = 0; j < s.dim; ++j) s.names.push_back(fmt::format("x{}", j + 1));
  }
  bool any = false;
  for (Index j = 0; j < target.dim; ++j) any = any || is_log(target, j);
  s.log.clear();
  if (!any) return s;
  for (Index j = 0; j < target.dim; ++j) {
    if (!is_log(target, j)) continue;
    if (target.lower(j) < 0)
      throw NumericalError(fmt::format("coordinate '{}' is sampled in log coordinates but its box starts at {} < 0",
                                       s.names[static_cast<std::size_t>(j)], target.lower(j)),
                           "sampler");
    s.lower(j) = target.lower(j) > 0 ? std::log(target.lower(j)) : -HUGE_VAL;
    s.upper(j) = std::log(target.upper(j));
  }
  s.log_density = [target](const VectorXd& z) {
    const VectorXd x = to_natural(target, z);
    if (!x.allFinite() || !inside(target, x)) return -HUGE_VAL;
    double jacobian = 0.0;  // log |dx/dz| = Σ_{log j} z_j
    for (Index j = 0; j < z.size(); ++j)
      if (is_log(target, j)) jacobian += z(j);
    return target.log_density(x) + jacobian;
  };
  const VectorXd at = target.mode && target.mode->size() == target.dim ? *target.mode : x0;
  if (target.mode) {
    if ((to_sampling(target, *target.mode).array() > -HUGE_VAL).all()) s.mode = to_sampling(target, *target.mode);
    else s.mode.reset();
  }
  if (target.covariance) {
    VectorXd inv(target.dim);
    for (Index j = 0; j < target.dim; ++j) inv(j) = is_log(target, j) ? 1.0 / at(j) : 1.0;
    if (inv.allFinite()) s.covariance = inv.asDiagonal() * (*target.covariance) * inv.asDiagonal();
    else s.covariance.reset();
  }
  return s;
}

EtaPrior eta_prior_from_string(std::string_view name) {
  if (name == "uniform") return EtaPrior::uniform;
  if (name == "log_uniform") return EtaPrior::log_uniform;
  throw std::invalid_argument(fmt::format("unknown prior '{}' (uniform, log_uniform)", name));
}

std::string to_string(EtaPrior prior) { return prior == EtaPrior::uniform ? "uniform" : "log_uniform"; }

double log_eta_prior(EtaPrior prior, const std::vector<Hyper>& hypers, const VectorXd& eta) {
  if (static_cast<std::size_t>(eta.size()) != hypers.size())
    throw std::invalid_argument(fmt::format("log_eta_prior: {} values for {} hyperparameters", eta.size(), hypers.size()));
  double lp = 0.0;
  for (std::size_t j = 0; j < hypers.size(); ++j) {
    const double v = eta(static_cast<Index>(j));
    if (!(v >= hypers[j].lower && v <= hypers[j].upper)) return -HUGE_VAL;
    if (prior == EtaPrior::log_uniform && hypers[j].log) {
      if (!(v > 0)) return -HUGE_VAL;
      lp -= std::log(v);
    }
  }
  return lp;
}

Target hyperparameter_target(const std::vector<Hyper>& hypers, std::function<double(const VectorXd&)> log_likelihood,
                             EtaPrior prior, bool log_coordinates) {
  Target t;
  t.dim = static_cast<Index>(hypers.size());
  t.lower.resize(t.dim);
  t.upper.resize(t.dim);
  for (Index j = 0; j < t.dim; ++j) {
    const Hyper& h = hypers[static_cast<std::size_t>(j)];
    t.lower(j) = h.lower;
    t.upper(j) = h.upper;
    t.names.push_back(h.name);
    t.log.push_back(log_coordinates && h.log && h.lower >= 0);
  }
  t.log_density = [hypers, prior, f = std::move(log_likelihood)](const VectorXd& eta) {
    const double lp = log_eta_prior(prior, hypers, eta);
    return lp == -HUGE_VAL ? lp : lp + f(eta);
  };
  return t;
}

// ------------------------------------------------------------------ running chains

namespace {

std::uint64_t chain_seed(std::uint64_t seed, int chain) {
  // SplitMix64 of (seed, chain): independent-looking engines for the chains.
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ULL * static_cast<std::uint64_t>(chain + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// Every transition of one chain (sampling coordinates), while the run decides its length.
struct Raw {
  MatrixXd draws;  // steps × dim (capacity grows)
  VectorXd lp;
  long size = 0;
  void reserve(long n, Index dim) {
    if (draws.rows() >= n) return;
    const long cap = std::max<long>(n, 2 * static_cast<long>(draws.rows()));
    draws.conservativeResize(cap, dim);
    lp.conservativeResize(cap);
  }
};

void run_to(const Sampler& sampler, const Target& st, SamplerState& state, Raw& raw, long total, long burn_end) {
  if (total <= raw.size) return;
  raw.reserve(total, st.dim);
  while (raw.size < total) {
    const bool burning = raw.size < burn_end;
    const long until = burning ? std::min(total, burn_end) : total;
    const long n = until - raw.size;
    sampler.advance(st, state, raw.draws.middleRows(raw.size, n), raw.lp.segment(raw.size, n), burning);
    raw.size = until;
  }
}

nlohmann::json rl_json(const RafteryLewis& r, const std::string& coordinate) {
  return {{"burn_in", r.burn_in}, {"draws", r.draws},      {"thin", r.thin},
          {"minimum", r.minimum}, {"dependence", r.dependence}, {"enough", r.enough}, {"coordinate", coordinate}};
}

/// The worst Raftery–Lewis figures over chains and coordinates (the longest M + N).
RafteryLewis worst_rl(const std::vector<Raw>& raws, const std::vector<std::string>& names, const RafteryLewisOptions& o,
                      std::string& coordinate) {
  RafteryLewis worst;
  bool first = true;
  for (const auto& raw : raws)
    for (Index j = 0; j < raw.draws.cols(); ++j) {
      const RafteryLewis r = raftery_lewis(raw.draws.col(j).head(raw.size), o);
      if (first || r.burn_in + r.draws > worst.burn_in + worst.draws) {
        worst = r;
        coordinate = names[static_cast<std::size_t>(j)];
        first = false;
      }
    }
  return worst;
}

double jacobian(const Target& target, const VectorXd& z) {
  double s = 0.0;
  for (Index j = 0; j < z.size(); ++j)
    if (is_log(target, j)) s += z(j);
  return s;
}

/// Appends the kept transitions of raw rows [from, to) (kept: (t − burn + 1) % thin == 0).
void keep(const Target& target, const Raw& raw, long from, long to, Chain& chain) {
  std::vector<long> rows;
  for (long t = std::max(from, chain.burn_in); t < to; ++t)
    if ((t - chain.burn_in + 1) % chain.thin == 0) rows.push_back(t);
  const Index old = chain.draws.rows(), dim = raw.draws.cols();
  chain.draws.conservativeResize(old + static_cast<Index>(rows.size()), dim);
  chain.log_density.conservativeResize(old + static_cast<Index>(rows.size()));
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const VectorXd z = raw.draws.row(rows[i]).transpose();
    chain.draws.row(old + static_cast<Index>(i)) = to_natural(target, z).transpose();
    chain.log_density(old + static_cast<Index>(i)) = raw.lp(rows[i]) - jacobian(target, z);
  }
  // Accepted transitions after burn-in: a continuous proposal equal to the current
  // point has probability zero, so a transition was accepted exactly when the point moved.
  for (long t = std::max(from, chain.burn_in); t < to; ++t) {
    ++chain.transitions;
    if (t > 0 && raw.draws.row(t) != raw.draws.row(t - 1)) ++chain.accepted;
  }
  chain.acceptance =
      chain.transitions > 0 ? static_cast<double>(chain.accepted) / static_cast<double>(chain.transitions) : 0.0;
}

}  // namespace

ChainSet sample(const Sampler& sampler, const Target& target, const VectorXd& x0, const SampleOptions& o) {
  if (o.chains < 1 || o.thin < 1 || o.draws < 0 || o.max_steps < 2)
    throw std::invalid_argument("sample: need chains ≥ 1, thin ≥ 1, draws ≥ 0, max_steps ≥ 2");
  const Target st = sampling_target(target, x0);
  if (x0.size() != target.dim || !inside(target, x0))
    throw NumericalError("the sampler's start is outside the target's box", "sampler");
  const VectorXd z0 = to_sampling(target, x0);
  if (!std::isfinite(st.log_density(z0)))
    throw NumericalError("the target's log density is not finite at the start", "sampler");
  ChainSet set;
  set.names = st.names;
  const int m = o.chains;

  // Starts: x0, the given ones, then N(x0, 4Π₀) draws kept inside the support.
  std::string proposal_note;
  const MatrixXd pi0 = initial_proposal(st, z0, &proposal_note);
  std::vector<VectorXd> starts{z0};
  std::mt19937_64 start_rng(chain_seed(o.seed, -1));
  std::normal_distribution<double> normal;
  const MatrixXd L = m > 1 ? proposal_factor(4.0 * pi0) : MatrixXd();
  for (int c = 1; c < m; ++c) {
    if (static_cast<std::size_t>(c - 1) < o.starts.size()) {
      const VectorXd& given = o.starts[static_cast<std::size_t>(c - 1)];
      if (given.size() != target.dim || !inside(target, given))
        throw NumericalError(fmt::format("start {} of the sampler is outside the target's box", c + 1), "sampler");
      starts.push_back(to_sampling(target, given));
      continue;
    }
    VectorXd z = z0;
    for (int attempt = 0; attempt < 100; ++attempt) {
      VectorXd e(st.dim);
      for (Index j = 0; j < st.dim; ++j) e(j) = normal(start_rng);
      const VectorXd y = z0 + L * e;
      if (inside(st, y) && std::isfinite(st.log_density(y))) {
        z = y;
        break;
      }
    }
    if (z == z0) set.run_warnings.push_back(fmt::format("chain {} starts at x0: no dispersed start was found", c + 1));
    starts.push_back(z);
  }
  std::vector<SamplerState> states;
  std::vector<Raw> raws(static_cast<std::size_t>(m));
  for (int c = 0; c < m; ++c) {
    states.push_back(sampler.start(st, starts[static_cast<std::size_t>(c)], chain_seed(o.seed, c)));
    if (states.back().x.size() != st.dim)
      throw PluginError(fmt::format("the sampler's start() returned a state of dimension {} for a target of {}",
                                    states.back().x.size(), st.dim));
  }
  const auto run_all = [&](long total, long burn_end) {
    for (int c = 0; c < m; ++c)
      run_to(sampler, st, states[static_cast<std::size_t>(c)], raws[static_cast<std::size_t>(c)], total, burn_end);
  };

  long burn = 0, total = 0;
  const bool fixed = o.draws > 0 && o.burn_in >= 0;
  nlohmann::json rl_report = nullptr;
  if (fixed) {
    burn = o.burn_in;
    total = burn + o.draws * o.thin;
    if (total > o.max_steps)
      throw NumericalError(fmt::format("burn_in + draws·thin = {} transitions exceed the limit of {}", total, o.max_steps),
                           "sampler");
    run_all(total, burn);
  } else {
    // Raftery–Lewis, twice (thesis §3.5).
    const long pilot = std::min(o.max_steps, std::max<long>(raftery_lewis_minimum(o.raftery_lewis), 100));
    const long pilot_burn = o.burn_in >= 0 ? o.burn_in : pilot;
    run_all(pilot, pilot_burn);
    const auto plan = [&](const RafteryLewis& r, long adapted) {
      const long b = o.burn_in >= 0 ? o.burn_in : std::max(r.burn_in, adapted);
      const long n = std::max(r.draws, o.draws * o.thin);
      return std::pair<long, long>{b, b + n};
    };
    std::string where1, where2;
    const RafteryLewis r1 = worst_rl(raws, st.names, o.raftery_lewis, where1);
    auto [b1, t1] = plan(r1, pilot_burn);
    bool capped = false;
    if (t1 > o.max_steps) t1 = o.max_steps, capped = true;
    run_all(t1, b1);
    const RafteryLewis r2 = worst_rl(raws, st.names, o.raftery_lewis, where2);
    auto [b2, t2] = plan(r2, std::max(pilot_burn, b1));
    if (t2 > o.max_steps) t2 = o.max_steps, capped = true;
    run_all(t2, b2);
    total = std::max(t1, t2);
    burn = b2;
    if (capped)
      set.run_warnings.push_back(fmt::format("Raftery–Lewis asked for {} transitions per chain; capped at max_steps = {}",
                                             std::max(r1.burn_in + r1.draws, r2.burn_in + r2.draws), o.max_steps));
    if (!r2.enough)
      set.run_warnings.push_back("Raftery–Lewis: the chain did not cross its quantile often enough to estimate its "
                                 "dependence; the figures are a guess");
    if (burn >= total) {
      set.run_warnings.push_back(fmt::format("the burn-in ({}) left no draws; kept the second half of the chain", burn));
      burn = total / 2;
    }
    rl_report = {{"q", o.raftery_lewis.q},
                 {"r", o.raftery_lewis.r},
                 {"s", o.raftery_lewis.s},
                 {"epsilon", o.raftery_lewis.epsilon},
                 {"pilot", pilot},
                 {"first", rl_json(r1, where1)},
                 {"second", rl_json(r2, where2)}};
  }
  for (int c = 0; c < m; ++c) {
    Chain chain;
    chain.burn_in = burn;
    chain.thin = o.thin;
    keep(target, raws[static_cast<std::size_t>(c)], 0, total, chain);
    chain.state = std::move(states[static_cast<std::size_t>(c)]);
    set.chains.push_back(std::move(chain));
  }
  set.diagnostics["proposal"] = proposal_note;
  set.diagnostics["burn_in"] = burn;
  set.diagnostics["thin"] = o.thin;
  set.diagnostics["seed"] = o.seed;
  if (!rl_report.is_null()) set.diagnostics["raftery_lewis"] = rl_report;
  diagnose(set);
  return set;
}

void extend(const Sampler& sampler, const Target& target, ChainSet& set, long more) {
  if (more < 0) throw std::invalid_argument("extend: more < 0");
  if (more == 0 || set.chains.empty()) return;
  const Target st = sampling_target(target, to_natural(target, set.chains.front().state.x));
  for (auto& chain : set.chains) {
    Raw raw;
    const long steps = more * chain.thin;
    const long from = chain.burn_in + chain.transitions;  // the index of the next transition
    // Raw rows are offset by `from − 1`: row 0 repeats the current point (for the
    // acceptance count), rows 1..steps are the new transitions.
    raw.reserve(steps + 1, st.dim);
    raw.draws.row(0) = chain.state.x.transpose();
    raw.lp(0) = chain.state.log_density;
    sampler.advance(st, chain.state, raw.draws.middleRows(1, steps), raw.lp.segment(1, steps), false);
    raw.size = steps + 1;
    Chain tail;
    tail.burn_in = chain.burn_in - (from - 1);
    tail.thin = chain.thin;
    keep(target, raw, 1, raw.size, tail);
    const Index old = chain.draws.rows();
    chain.draws.conservativeResize(old + tail.draws.rows(), chain.draws.cols());
    chain.draws.bottomRows(tail.draws.rows()) = tail.draws;
    chain.log_density.conservativeResize(old + tail.log_density.size());
    chain.log_density.tail(tail.log_density.size()) = tail.log_density;
    chain.transitions += tail.transitions;
    chain.accepted += tail.accepted;
    chain.acceptance = static_cast<double>(chain.accepted) / static_cast<double>(std::max<long>(1, chain.transitions));
  }
  diagnose(set);
}

void diagnose(ChainSet& set) {
  auto& d = set.diagnostics;
  const std::size_t m = set.chains.size();
  if (m == 0) return;
  const Index dim = set.chains.front().draws.cols();
  d["chains"] = m;
  d["draws"] = set.chains.front().draws.rows();
  d["steps"] = set.chains.front().state.steps;
  nlohmann::json acc = nlohmann::json::array();
  double mean_acc = 0.0;
  for (const auto& c : set.chains) {
    acc.push_back(c.acceptance);
    mean_acc += c.acceptance / static_cast<double>(m);
  }
  d["acceptance"] = {{"chains", acc}, {"mean", mean_acc}};
  std::vector<std::string> warnings = set.run_warnings;
  nlohmann::json ess = nlohmann::json::object(), ess_b = nlohmann::json::object(), rhat = nlohmann::json::object();
  double min_ess = HUGE_VAL, max_rhat = 0.0;
  for (Index j = 0; j < dim; ++j) {
    const std::string& name = set.names[static_cast<std::size_t>(j)];
    double e = 0.0, b = 0.0;
    std::vector<VectorXd> columns;
    for (const auto& c : set.chains) {
      e += ess_monotone(c.draws.col(j));
      b += ess_batch_means(c.draws.col(j));
      columns.emplace_back(c.draws.col(j));
    }
    ess[name] = e;
    ess_b[name] = b;
    min_ess = std::min(min_ess, e);
    if (m >= 2) {
      const double r = split_rhat(columns);
      rhat[name] = std::isfinite(r) ? nlohmann::json(r) : nlohmann::json(nullptr);
      if (std::isfinite(r)) max_rhat = std::max(max_rhat, r);
      else warnings.push_back(fmt::format("R̂ of '{}' is undefined: the chains did not move", name));
    }
  }
  d["ess"] = ess;
  d["ess_batch"] = ess_b;
  if (m >= 2) d["rhat"] = rhat;
  if (mean_acc < 0.05 || mean_acc > 0.9)
    warnings.push_back(fmt::format("acceptance {:.3f} is far from the 0.2–0.5 where random-walk chains mix", mean_acc));
  if (min_ess < 100)
    warnings.push_back(fmt::format("the smallest effective sample size is {:.1f} (< 100): the chain mixes poorly", min_ess));
  if (max_rhat > 1.1) warnings.push_back(fmt::format("R̂ = {:.3f} > 1.1: the chains disagree", max_rhat));
  d["warnings"] = warnings;
}

}  // namespace mcmc

std::vector<std::string> mcmc::ChainSet::warnings() const {
  std::vector<std::string> out;
  if (diagnostics.contains("warnings"))
    for (const auto& w : diagnostics["warnings"]) out.push_back(w.get<std::string>());
  return out;
}

MatrixXd mcmc::ChainSet::pooled() const {
  Index rows = 0;
  for (const auto& c : chains) rows += c.draws.rows();
  MatrixXd out(rows, chains.empty() ? 0 : chains.front().draws.cols());
  Index at = 0;
  for (const auto& c : chains) {
    out.middleRows(at, c.draws.rows()) = c.draws;
    at += c.draws.rows();
  }
  return out;
}

VectorXd mcmc::ChainSet::pooled_log_density() const {
  Index rows = 0;
  for (const auto& c : chains) rows += c.log_density.size();
  VectorXd out(rows);
  Index at = 0;
  for (const auto& c : chains) {
    out.segment(at, c.log_density.size()) = c.log_density;
    at += c.log_density.size();
  }
  return out;
}

}  // namespace bayesid
