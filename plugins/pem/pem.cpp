// The prediction-error method for output-error models (thesis §2.3, eq. 2.21–2.24, and
// §3.1, eq. 3.1–3.7; MATLAB's `oe`):
//
//     θ̂ = argmin V_N(θ),   V_N(θ) = 1/N Σ_t ε(t, θ)²,   ε(t, θ) = y(t) − B(q)/F(q) u(t)   (2.22)
//
// minimised by Levenberg–Marquardt (Ceres' trust-region solver, through
// Optimizer::minimize_least_squares) with the analytic Jacobian −ψ(t, θ) of eq. 3.5/3.7
// obtained by filtering (uncertainty.cpp, Predictor). Per order:
//  1. starts: the ARX (equation-error) least-squares estimate F̂y = B̂u + e, and one
//     instrumental-variable step from it (instruments: the simulated output B̂/F̂ u
//     instead of y — the idea of MATLAB's iv4 start for `oe`); with order selection also
//     the previous order's estimate padded with a zero b and f (the same transfer
//     function, so V_N can only fall with the order). An unstable F̂ of a start has its
//     roots reflected into the unit disc (oe/rational.hpp, `stabilized`).
//  2. LM from the start with the lowest V_N. F stays stable throughout: an unstable F is
//     an inadmissible point, which the trust region answers with a shorter step.
//  3. restarts where it pays: when the run did not converge, or ended with a root of F
//     within 1e-3 of the unit circle (pinned on the stability boundary by declined steps),
//     LM runs again from the next-best start (at most `restarts` times); the lowest V_N
//     wins. A fit still on the boundary is reported (a warning naming the orders).
// Result: θ (the chosen order in the model's layout, interfaces.hpp OutputErrorModel),
// σ̂² = N V_N(θ̂)/(N − d), the asymptotic covariance Σ̂ = σ̂²(Σ ψψᵀ)⁻¹ (eq. 3.6: P/N) from
// a QR factor of the Jacobian (never the normal equations), g = I(θ̂) (eq. 3.19) published
// by the pipeline, and the criterion V_N(θ̂). Order selection over the family of
// `oe(orders=[lo, hi])`: BIC = N log V_N + d log N, AIC = N log V_N + 2d (MATLAB's
// definitions), or the oracle: the best impulse-response fit (eq. 3.27) against the
// truth (PPEM+OR).
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/QR>
#include <algorithm>
#include <bayesid/metrics.hpp>
#include <cmath>

#include "oe/rational.hpp"
#include "pem.hpp"

namespace {

using bayesid::OutputErrorModel;
using bayesid::OutputErrorOrder;
using bayesid::Workspace;
using bayesid::pem::Predictor;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

enum class Select { none, bic, aic, oracle };

struct Fit {
  OutputErrorOrder order;
  VectorXd theta;  ///< [b; f] of this order
  double V = HUGE_VAL;  ///< V_N(θ̂) = ‖ε‖²/N
  double bic = 0, aic = 0, fit = NAN;
  int iterations = 0, runs = 0;
  bool converged = false;
  std::string start, message;
  double radius = 0;  ///< largest root modulus of F̂
};

// θ = [b; f] of `order` from a least-squares problem on the ARX rows (instruments Z = Φ
// for ARX, the simulated-output regressors for IV): solve ZᵀΦ θ = Zᵀy by column-pivoted QR.
VectorXd arx_like(const VectorXd& u, const VectorXd& y, const VectorXd& x, OutputErrorOrder o, bool iv,
                  const VectorXd& yreg) {
  const Index start = std::max(o.nf, o.nk + o.nb - 1), rows = u.size() - start, d = o.nb + o.nf;
  MatrixXd phi(rows, d), z(rows, d);
  for (Index r = 0; r < rows; ++r) {
    const Index t = start + r;
    for (Index j = 0; j < o.nb; ++j) phi(r, j) = z(r, j) = u(t - o.nk - j);
    for (Index i = 0; i < o.nf; ++i) {
      phi(r, o.nb + i) = -yreg(t - i - 1);
      z(r, o.nb + i) = -x(t - i - 1);
    }
  }
  const VectorXd target = y.tail(rows);
  VectorXd theta = iv ? VectorXd(Eigen::ColPivHouseholderQR<MatrixXd>(z.transpose() * phi).solve(z.transpose() * target))
                      : VectorXd(Eigen::ColPivHouseholderQR<MatrixXd>(phi).solve(target));
  if (!theta.allFinite()) theta.setZero();
  theta.tail(o.nf) = bayesid::oe::stabilized(theta.tail(o.nf));
  return theta;
}

class PemStage final : public bayesid::Stage {
 public:
  PemStage(bayesid::Config config, Select select, std::shared_ptr<const bayesid::Optimizer> optimizer,
           std::shared_ptr<const bayesid::Sampler> sampler, int restarts)
      : config_(std::move(config)),
        select_(select),
        optimizer_(std::move(optimizer)),
        sampler_(std::move(sampler)),
        restarts_(restarts) {}

  void check(const bayesid::Model& model, const bayesid::Dataset& shape) const override {
    const auto* oe = dynamic_cast<const OutputErrorModel*>(&model);
    if (oe == nullptr) config_.fail("", "pem estimates output-error models: start the pipeline with 'oe(...)'");
    if (shape.inputs() != 1)
      config_.fail("", fmt::format("pem estimates a one-input output-error model; the run has {} inputs (choose one "
                                   "with --input)",
                                   shape.inputs()));
    const auto orders = oe->orders();
    if (select_ == Select::none && orders.size() > 1)
      config_.fail("select", fmt::format("the model is a family of {} orders: choose one with select=bic, aic or "
                                         "oracle (or give oe(nb=.., nf=..))",
                                         orders.size()));
  }

  void run(Workspace& ws) const override {
    const auto* oe = dynamic_cast<const OutputErrorModel*>(&ws.model());
    if (oe == nullptr) throw bayesid::UsageError("pem estimates output-error models: start the pipeline with 'oe(...)'");
    const bayesid::Dataset& data = ws.data();
    const std::vector<OutputErrorOrder> orders = oe->orders();
    const OutputErrorOrder layout = oe->layout();
    // Everything that can be refused is refused before the first fit.
    if (select_ == Select::oracle && !ws.truth)
      throw bayesid::UsageError("pem(select=oracle) picks the order with the best fit to the true impulse response: "
                                "give it with --truth");
    if (ws.truth && ws.truth->cols() != 1)
      throw bayesid::DataError(fmt::format("the true impulse response has {} columns; oe has one input", ws.truth->cols()));
    if (data.samples() < ws.model().min_samples(data))
      throw bayesid::DataError(fmt::format("order nb={}, nf={} needs at least {} samples (more ARX rows than "
                                           "parameters); the record has {}: lower the order",
                                           layout.nb, layout.nf, ws.model().min_samples(data), data.samples()),
                               data.source);
    const VectorXd u = data.u.col(0), y = data.y.col(ws.output());
    const double N = static_cast<double>(data.samples());

    std::vector<Fit> fits;
    VectorXd previous;  // the previous order's θ
    OutputErrorOrder previous_order;
    for (const auto& order : orders) {
      Fit fit = fit_order(u, y, order, previous, previous_order);
      const double d = static_cast<double>(order.nb + order.nf);
      fit.bic = N * std::log(fit.V) + d * std::log(N);
      fit.aic = N * std::log(fit.V) + 2.0 * d;
      if (ws.truth) {
        const VectorXd g = bayesid::oe::impulse(fit.theta.head(order.nb), fit.theta.tail(order.nf), order.nk,
                                                ws.truth->rows());
        fit.fit = bayesid::impulse_fit(ws.truth->col(0), g);
      }
      previous = fit.theta;
      previous_order = order;
      fits.push_back(std::move(fit));
    }
    // One warning per kind of trouble, naming the orders (a family of 29 would repeat itself).
    const auto name = [](const Fit& f) {
      return f.order.nb == f.order.nf ? std::to_string(f.order.nb) : fmt::format("({}, {})", f.order.nb, f.order.nf);
    };
    std::vector<std::string> unconverged, boundary;
    for (const auto& f : fits) {
      if (!f.converged) unconverged.push_back(name(f));
      if (f.radius >= 1.0 - 1e-3) boundary.push_back(name(f));
    }
    if (!unconverged.empty())
      ws.warn(fmt::format("pem: Levenberg–Marquardt did not converge for order{} {} (the best point found is used; "
                          "see diagnostics.pem.orders)",
                          unconverged.size() == 1 ? "" : "s", fmt::join(unconverged, ", ")));
    if (!boundary.empty())
      ws.warn(fmt::format("pem: F ends with a root within 1e-3 of the unit circle (on the stability boundary) for "
                          "order{} {}",
                          boundary.size() == 1 ? "" : "s", fmt::join(boundary, ", ")));
    std::size_t best = 0;
    for (std::size_t i = 1; i < fits.size(); ++i) {
      const bool better = select_ == Select::aic      ? fits[i].aic < fits[best].aic
                          : select_ == Select::oracle ? fits[i].fit > fits[best].fit
                                                      : fits[i].bic < fits[best].bic;
      if (better) best = i;
    }
    publish(ws, u, y, layout, fits, best);
  }

 private:
  Fit fit_order(const VectorXd& u, const VectorXd& y, OutputErrorOrder order, const VectorXd& previous,
                OutputErrorOrder previous_order) const {
    auto predictor = std::make_shared<Predictor>(u, y, order);
    const Index d = order.nb + order.nf;
    // Starts: ARX, IV from the ARX model's simulated output, the previous order padded.
    std::vector<std::pair<std::string, VectorXd>> starts;
    const VectorXd arx = arx_like(u, y, y, order, false, y);
    starts.emplace_back("arx", arx);
    {
      VectorXd x(u.size());
      bayesid::oe::filter(arx.head(order.nb), arx.tail(order.nf), order.nk, u, x);
      starts.emplace_back("iv", arx_like(u, y, x, order, true, y));
    }
    if (previous.size() > 0 && previous_order.nb <= order.nb && previous_order.nf <= order.nf) {
      VectorXd p = VectorXd::Zero(d);
      p.head(previous_order.nb) = previous.head(previous_order.nb);
      p.segment(order.nb, previous_order.nf) = previous.tail(previous_order.nf);
      starts.emplace_back("previous order", p);
    }
    std::vector<std::pair<double, std::size_t>> ranked;
    for (std::size_t i = 0; i < starts.size(); ++i) ranked.emplace_back(predictor->sum_of_squares(starts[i].second), i);
    std::sort(ranked.begin(), ranked.end());

    bayesid::LeastSquaresObjective problem;
    problem.residuals = u.size();
    problem.dim = d;
    problem.evaluate = [&predictor](const VectorXd& x, VectorXd& r, MatrixXd* J) { return predictor->residuals(x, r, J); };

    Fit fit;
    fit.order = order;
    for (std::size_t k = 0; k < ranked.size() && static_cast<int>(k) <= restarts_; ++k) {
      const auto& [name, x0] = starts[ranked[k].second];
      if (!std::isfinite(ranked[k].first)) continue;
      const bayesid::OptimizeResult r = optimizer_->minimize_least_squares(problem, x0);
      ++fit.runs;
      fit.iterations += r.iterations;
      const double V = r.value / static_cast<double>(u.size());
      if (V < fit.V) {
        fit.V = V;
        fit.theta = r.x;
        fit.converged = r.converged;
        fit.start = name;
        fit.message = r.message;
      }
      if (fit.theta.size() == d) fit.radius = bayesid::oe::spectral_radius(fit.theta.tail(order.nf));
      // Restart only where it pays: a run that stopped before a tolerance was met, or one
      // that ended pinned against |z| = 1 (declined steps shrink the trust region until LM
      // "converges" on the stability boundary: a padded previous order stuck there would
      // carry the same V_N to every higher order). The lowest V_N wins.
      if (fit.converged && fit.radius < 1.0 - 1e-3) break;
    }
    if (fit.theta.size() == 0) throw bayesid::NumericalError("no admissible start (every F unstable)", "pem");
    if (!(fit.V > 0) || !std::isfinite(fit.V)) {
      // An exact fit (noise-free data): log V = −∞ would make BIC/AIC meaningless.
      fit.V = std::max(fit.V, 1e-300);
    }
    return fit;
  }

  void publish(Workspace& ws, const VectorXd& u, const VectorXd& y, OutputErrorOrder layout, const std::vector<Fit>& fits,
               std::size_t best) const {
    const Fit& chosen = fits[best];
    const OutputErrorOrder o = chosen.order;
    const Index d = o.nb + o.nf, n = u.size();
    auto predictor = std::make_shared<Predictor>(u, y, o);
    VectorXd r;
    MatrixXd J;
    predictor->residuals(chosen.theta, r, &J);
    const double sigma2 = r.squaredNorm() / static_cast<double>(std::max<Index>(1, n - d));
    // Σ̂ = σ̂² (JᵀJ)⁻¹ = σ̂² P R⁻¹R⁻ᵀ Pᵀ from J = QRPᵀ (eq. 3.6).
    Eigen::ColPivHouseholderQR<MatrixXd> qr(J);
    MatrixXd cov(d, d);
    bool covariance = true;
    if (qr.rank() < d) {
      ws.warn(fmt::format("pem: the Jacobian of order nb={}, nf={} has rank {} of {} (a near pole-zero cancellation): "
                          "no asymptotic covariance and no confidence set",
                          o.nb, o.nf, qr.rank(), d));
      covariance = false;
    } else {
      const MatrixXd R = qr.matrixR().topLeftCorner(d, d).triangularView<Eigen::Upper>();
      MatrixXd Rinv = MatrixXd::Identity(d, d);
      R.triangularView<Eigen::Upper>().solveInPlace(Rinv);
      cov = qr.colsPermutation() * (Rinv * Rinv.transpose()) * qr.colsPermutation().transpose() * sigma2;
      if (!cov.allFinite()) {
        ws.warn("pem: the asymptotic covariance is not finite; none is reported");
        covariance = false;
      }
    }
    // θ and its covariance in the model's layout (smaller orders padded with zeros).
    VectorXd theta = VectorXd::Zero(layout.nb + layout.nf);
    std::vector<Index> index;
    for (Index j = 0; j < o.nb; ++j) index.push_back(j);
    for (Index i = 0; i < o.nf; ++i) index.push_back(layout.nb + i);
    for (Index a = 0; a < d; ++a) theta(index[static_cast<std::size_t>(a)]) = chosen.theta(a);
    ws.theta = theta;
    ws.sigma2 = sigma2;
    ws.uncertainty.reset();
    if (covariance) {
      MatrixXd full = MatrixXd::Zero(theta.size(), theta.size());
      for (Index a = 0; a < d; ++a)
        for (Index b = 0; b < d; ++b) full(index[static_cast<std::size_t>(a)], index[static_cast<std::size_t>(b)]) = cov(a, b);
      ws.covariance = full;
      try {
        ws.uncertainty = std::make_shared<bayesid::pem::Uncertainty>(predictor, chosen.theta, cov, sigma2, sampler_);
      } catch (const bayesid::NumericalError& e) {
        ws.warn(fmt::format("pem: no confidence set: {}", e.what()));
      }
    } else {
      ws.covariance.reset();
    }
    // V_N in the user's units (the output was divided by scaling.output).
    const double s2 = ws.scaling.output * ws.scaling.output, N = static_cast<double>(n);
    const double shift = N * std::log(s2);
    ws.result["criterion"] = chosen.V * s2;
    ws.result["order"] = {{"nb", o.nb}, {"nf", o.nf}, {"nk", o.nk}};
    nlohmann::json curve = nlohmann::json::array();
    for (const auto& f : fits) {
      nlohmann::json c = {{"nb", f.order.nb},   {"nf", f.order.nf},     {"V", f.V * s2},
                          {"bic", f.bic + shift}, {"aic", f.aic + shift}, {"iterations", f.iterations},
                          {"runs", f.runs},       {"converged", f.converged}, {"start", f.start},
                          {"max_root", f.radius}};
      if (std::isfinite(f.fit)) c["fit"] = f.fit;
      curve.push_back(std::move(c));
    }
    static const char* names[] = {"none", "bic", "aic", "oracle"};
    ws.diagnostics["pem"] = {{"select", names[static_cast<int>(select_)]},
                             {"chosen", {{"nb", o.nb}, {"nf", o.nf}, {"nk", o.nk}}},
                             {"orders", std::move(curve)},
                             {"message", chosen.message}};
  }

  bayesid::Config config_;
  Select select_;
  std::shared_ptr<const bayesid::Optimizer> optimizer_;
  std::shared_ptr<const bayesid::Sampler> sampler_;
  int restarts_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "pem", "prediction-error method for output-error models (thesis eq. 2.22, 3.5–3.7; "
                                    "MATLAB oe), with order selection");
  schema.describe(
      "Minimises V_N(theta) = 1/N sum (y - B/F u)^2 over theta = [b; f] of the oe model before it by "
      "Levenberg-Marquardt (the optimizer's least-squares solver) with the analytic Jacobian psi obtained by "
      "filtering. Starts: the ARX least-squares estimate and one instrumental-variable step from it (and, "
      "when selecting, the previous order's estimate padded with zeros), each with its unstable roots of F "
      "reflected into the unit disc; LM runs from the best start, and again from the next ones (at most "
      "`restarts` times) when it did not converge or ended on the stability boundary. F stays "
      "stable: an unstable F is a rejected step. Results: theta, sigma2 = N V_N/(N - d), the asymptotic "
      "covariance sigma2 (sum psi psi^T)^-1 (eq. 3.6, as theta_std), the criterion V_N and the order; g is "
      "the impulse response of the chosen model (the model's n lags). With oe(orders=[lo, hi]) every order "
      "nb = nf = k is fitted and `select` keeps one: bic (N log V_N + d log N), aic (N log V_N + 2d) or "
      "oracle (the best impulse-response fit to --truth, PPEM+OR); diagnostics.pem holds the curve. The "
      "estimate leaves the confidence sets asymp (eq. 3.8-3.9, 3.20) and lik (eq. 3.10-3.11, 3.21) for "
      "`confidence`.");
  schema.add(param::enumeration("select", {"none", "bic", "aic", "oracle"},
                                "order selection over oe(orders=[lo, hi]): none (one order), bic, aic, or oracle "
                                "(best impulse-response fit to --truth)")
                 .def_spec("none"));
  schema.add(param::component("optimizer", Kind::optimizer, "the least-squares solver (Levenberg-Marquardt)")
                 .def_spec("ceres(max_iterations=100, function_tolerance=1e-6, parameter_tolerance=1e-10)"));
  schema.add(param::integer("restarts", "most further LM runs from the next-best starts, made only when a run did "
                                        "not converge or ended on the stability boundary")
                 .def(1)
                 .in(Range::closed(0, 2)));
  schema.add(param::component("sampler", Kind::sampler, "the MCMC sampler of the likelihood confidence set (lik)")
                 .def_spec("rwmh"));
  schema.need("model").need("output_error").provide("estimate").provide("uncertainty");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    const std::string& s = c.string("select");
    const Select select = s == "bic" ? Select::bic : s == "aic" ? Select::aic : s == "oracle" ? Select::oracle : Select::none;
    auto optimizer = c.make<Optimizer>("optimizer");
    if (!optimizer->solves_least_squares())
      c.fail("optimizer", fmt::format("optimizer '{}' does not solve least-squares problems (use ceres)",
                                      c.component("optimizer").name()));
    return std::make_unique<PemStage>(c, select, std::move(optimizer), c.make<Sampler>("sampler"),
                                      static_cast<int>(c.integer("restarts")));
  });
}

}  // namespace

BAYESID_PLUGIN("pem", "0.1.0", register_components)
