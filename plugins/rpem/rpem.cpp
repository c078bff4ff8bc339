// Recursive prediction-error method for output-error models (thesis §2.3.2, eq. 2.25–2.26;
// Ljung 1999 §11.4, Ljung & Söderström 1983; MATLAB's roe / recursiveOE), as a streaming
// stage: `oe(orders=[1, 20]) | rpem(forget=0.998, select=bic)` (PPEM BIC / PPEM OR of
// Table 4.3 and Fig. 4.4).
//
// Every candidate order (nb, nf) of the oe model runs its own recursion, one sample at a
// time, O(d²) per sample (d = nb + nf):
//
//   φ(t)  = [u(t−nk) … u(t−nk−nb+1), −x(t−1) … −x(t−nf)]     x: the model's simulated output
//   ŷ(t)  = θ̂(t−1)ᵀφ(t),   ε(t) = y(t) − ŷ(t)                  (the OE predictor, H = 1)
//   ψ(t)  = φ(t) − Σ_i f̂_i(t−1) ψ(t−i)                          (ψ = φ/F̂: the gradient of ŷ)
//   S(t)  = γ + ψᵀPψ,   K(t) = Pψ / S(t)
//   θ̂(t)  = θ̂(t−1) + K(t) ε(t)                                  (2.25: μQ⁻¹ = P, ∇V = −ψε)
//   P(t)  = (P − PψψᵀP / S(t)) / γ                               (the forgetting of 2.26)
//   x(t)  = θ̂(t)ᵀφ(t)                                            (a posteriori simulated output)
//
// with the stability monitoring of Ljung (1999, §11.7): a step that leaves F̂ unstable is
// halved until F̂ is stable (Schur–Cohn, oe/rational.hpp), at most 10 times, else skipped
// (the gain and P are kept: the data still inform P). θ̂(0) = 0, P(0) = p0·I (MATLAB's
// default 1e4), ψ and x zero before the first sample.
//
// The order is chosen at each update (every `every` samples from `init` on, the updates
// of `online`) among the candidates' current estimates:
//   bic     N_γ log(V_γ/N_γ) + d log N_γ over the forgetting-weighted loss (2.26) of the a
//           priori errors, V_γ(k) = Σ γ^{k−t} ε(t)², N_γ(k) = Σ γ^{k−t} (the effective number
//           of samples; N and V_N of the batch BIC when γ = 1);
//   oracle  the best impulse-response fit (4.57) to the truth in force at k (PPEM OR).
// Each update records k, the chosen order, the fit against the truth in force at k (when
// known), seconds (the recursions since the previous update plus the selection) and
// cumulative_seconds. The estimate at the end: the chosen order's θ̂ in the model's
// layout (smaller orders padded with zeros), σ² = V_γ/N_γ.
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/metrics.hpp>
#include <bayesid/plugin.hpp>
#include <chrono>
#include <cmath>

#include "oe/rational.hpp"

namespace {

using bayesid::Dataset;
using bayesid::OutputErrorModel;
using bayesid::OutputErrorOrder;
using bayesid::Workspace;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

enum class Select { none, bic, oracle };

struct Options {
  double forget = 0.998;
  Select select = Select::none;
  std::string select_name = "none";
  Index every = 10;
  Index init = 300;
  double p0 = 1e4;
};

constexpr int kHalvings = 10;

// One order's recursion (the comment at the top).
class Candidate {
 public:
  Candidate(OutputErrorOrder order, double p0)
      : order_(order), d_(order.nb + order.nf), theta_(VectorXd::Zero(d_)), P_(p0 * MatrixXd::Identity(d_, d_)),
        phi_(d_), psi_(d_), Ppsi_(d_), step_(d_), trial_(d_), psi_past_(MatrixXd::Zero(d_, std::max<Index>(order.nf, 1))),
        x_past_(VectorXd::Zero(std::max<Index>(order.nf, 1))) {}

  // One sample: `u_past(j)` = u(t − j) for j = 0..(nk + NB − 1) (the caller's shared history).
  void step(const VectorXd& u_past, double y, double gamma) {
    const Index nb = order_.nb, nf = order_.nf, nk = order_.nk;
    for (Index j = 0; j < nb; ++j) phi_(j) = u_past(nk + j);
    for (Index i = 0; i < nf; ++i) phi_(nb + i) = -x_past_(i);
    const double eps = y - theta_.dot(phi_);
    // ψ(t) = φ(t) − Σ f_i ψ(t−i)
    psi_ = phi_;
    for (Index i = 0; i < nf; ++i) psi_.noalias() -= theta_(nb + i) * psi_past_.col(i);
    Ppsi_.noalias() = P_.selfadjointView<Eigen::Lower>() * psi_;
    const double S = gamma + psi_.dot(Ppsi_);
    if (std::isfinite(S) && S > 0 && std::isfinite(eps)) {
      step_ = (eps / S) * Ppsi_;
      double h = 1.0;
      int halvings = 0;
      for (; halvings <= kHalvings; ++halvings, h *= 0.5) {
        trial_ = theta_ + h * step_;
        if (bayesid::oe::stable(trial_.tail(nf))) break;
      }
      if (halvings <= kHalvings) {
        theta_.swap(trial_);
        if (halvings > 0) ++halved_;
      } else {
        ++skipped_;
      }
      P_.selfadjointView<Eigen::Lower>().rankUpdate(Ppsi_, -1.0 / S);
      P_.triangularView<Eigen::Lower>() *= 1.0 / gamma;
    }
    loss_ = gamma * loss_ + eps * eps;
    weight_ = gamma * weight_ + 1.0;
    // Shift the histories: x(t) = θ̂(t)ᵀφ(t), ψ(t).
    if (nf > 0) {
      for (Index i = nf - 1; i > 0; --i) {
        x_past_(i) = x_past_(i - 1);
        psi_past_.col(i) = psi_past_.col(i - 1);
      }
      x_past_(0) = theta_.dot(phi_);
      psi_past_.col(0) = psi_;
    }
  }

  [[nodiscard]] const OutputErrorOrder& order() const { return order_; }
  [[nodiscard]] Index dim() const { return d_; }
  [[nodiscard]] const VectorXd& theta() const { return theta_; }
  /// P(t) (lower triangle kept; symmetric).
  [[nodiscard]] MatrixXd covariance_factor() const { return P_.selfadjointView<Eigen::Lower>(); }
  [[nodiscard]] double loss() const { return loss_; }
  [[nodiscard]] double weight() const { return weight_; }
  [[nodiscard]] double bic() const {
    const double v = std::max(loss_ / weight_, 1e-300);
    return weight_ * std::log(v) + static_cast<double>(d_) * std::log(weight_);
  }
  [[nodiscard]] VectorXd impulse(Index length) const {
    return bayesid::oe::impulse(theta_.head(order_.nb), theta_.tail(order_.nf), order_.nk, length);
  }
  [[nodiscard]] long halved() const { return halved_; }
  [[nodiscard]] long skipped() const { return skipped_; }

 private:
  OutputErrorOrder order_;
  Index d_;
  VectorXd theta_;
  MatrixXd P_;
  VectorXd phi_, psi_, Ppsi_, step_, trial_;
  MatrixXd psi_past_;  // column i: ψ(t−1−i)
  VectorXd x_past_;    // x(t−1−i)
  double loss_ = 0, weight_ = 0;
  long halved_ = 0, skipped_ = 0;
};

class RpemStream final : public bayesid::StageStream {
 public:
  RpemStream(const Options& o, Workspace& ws) : o_(o) {
    const auto* oe = dynamic_cast<const OutputErrorModel*>(&ws.model());
    if (oe == nullptr) throw bayesid::UsageError("rpem estimates output-error models: start the pipeline with 'oe(...)'");
    layout_ = oe->layout();
    for (const auto& order : oe->orders()) candidates_.emplace_back(order, o_.p0);
    u_past_ = VectorXd::Zero(layout_.nk + layout_.nb);
    length_ = ws.model().impulse_length();
    updates_ = nlohmann::json::array();
  }

  std::vector<nlohmann::json> push(Workspace& ws, const Dataset& rows) override {
    std::vector<nlohmann::json> out;
    const Index out_col = rows.outputs() == 1 ? 0 : ws.output();
    for (Index i = 0; i < rows.samples(); ++i) {
      const auto start = std::chrono::steady_clock::now();
      sample(rows.u(i, 0), rows.y(i, out_col));
      pending_ += bayesid::seconds_since(start);
      const bool due = k_ == o_.init || (k_ > o_.init && (k_ - o_.init) % o_.every == 0);
      if (due) out.push_back(update(ws, false));
    }
    return out;
  }

  std::vector<nlohmann::json> finish(Workspace& ws) override {
    std::vector<nlohmann::json> out;
    if (k_ == 0) throw bayesid::DataError("rpem: the stream ended before its first sample", ws.data().source);
    bool partial = false;
    if (last_update_ != k_) {
      out.push_back(update(ws, true));
      partial = true;
    }
    const Candidate& c = candidates_[chosen_];
    const OutputErrorOrder o = c.order();
    VectorXd theta = VectorXd::Zero(layout_.nb + layout_.nf);
    theta.head(o.nb) = c.theta().head(o.nb);
    theta.segment(layout_.nb, o.nf) = c.theta().tail(o.nf);
    ws.theta = theta;
    ws.sigma2 = c.loss() / c.weight();
    ws.covariance.reset();
    ws.uncertainty.reset();
    ws.result["updates"] = updates_;
    ws.result["order"] = {{"nb", o.nb}, {"nf", o.nf}, {"nk", o.nk}};
    long halved = 0, skipped = 0;
    nlohmann::json orders = nlohmann::json::array();
    for (const auto& cand : candidates_) {
      halved += cand.halved();
      skipped += cand.skipped();
      orders.push_back({{"nb", cand.order().nb},
                        {"nf", cand.order().nf},
                        {"bic", cand.bic()},
                        {"halved_steps", cand.halved()},
                        {"skipped_steps", cand.skipped()}});
    }
    nlohmann::json info = {{"select", o_.select_name},  {"forget", o_.forget},   {"every", o_.every},
                           {"init", o_.init},            {"p0", o_.p0},          {"samples", k_},
                           {"updates", updates_.size()}, {"partial_last_chunk", partial},
                           {"cumulative_seconds", cumulative_},
                           {"halved_steps", halved},     {"skipped_steps", skipped}};
    ws.result["rpem"] = info;
    info["orders"] = orders;
    ws.diagnostics["rpem"] = info;
    if (skipped > 0)
      ws.warn(fmt::format("rpem: {} steps would have left F unstable even when halved 10 times and were skipped", skipped));
    return out;
  }

 private:
  void sample(double u, double y) {
    if (!std::isfinite(u) || !std::isfinite(y))
      throw bayesid::DataError(fmt::format("rpem: sample {} is not finite", k_ + 1));
    // u_past(j) = u(t − j)
    for (Index j = u_past_.size() - 1; j > 0; --j) u_past_(j) = u_past_(j - 1);
    u_past_(0) = u;
    for (auto& c : candidates_) c.step(u_past_, y, o_.forget);
    ++k_;
  }

  nlohmann::json update(Workspace& ws, bool partial) {
    const auto start = std::chrono::steady_clock::now();
    const Eigen::MatrixXd* truth = ws.truth_at(k_);
    if (o_.select == Select::oracle && truth == nullptr)
      throw bayesid::UsageError("rpem(select=oracle) picks the order with the best fit to the true impulse response: "
                                "give it with --truth");
    std::vector<double> fits(candidates_.size(), NAN);
    if (truth != nullptr && truth->cols() == 1)
      for (std::size_t i = 0; i < candidates_.size(); ++i)
        fits[i] = bayesid::impulse_fit(truth->col(0), candidates_[i].impulse(truth->rows()));
    std::size_t best = 0;
    for (std::size_t i = 1; i < candidates_.size(); ++i) {
      const bool better = o_.select == Select::oracle ? fits[i] > fits[best] : candidates_[i].bic() < candidates_[best].bic();
      if (better) best = i;
    }
    chosen_ = best;
    const double seconds = pending_ + bayesid::seconds_since(start);
    pending_ = 0;
    cumulative_ += seconds;
    last_update_ = k_;
    const OutputErrorOrder o = candidates_[best].order();
    const double out_scale = ws.scaling.output;  // σ² in the user's units (Workspace::scaling)
    nlohmann::json u = {{"k", k_},
                        {"order", {{"nb", o.nb}, {"nf", o.nf}}},
                        {"sigma2", candidates_[best].loss() / candidates_[best].weight() * out_scale * out_scale},
                        {"seconds", seconds},
                        {"cumulative_seconds", cumulative_}};
    if (std::isfinite(fits[best])) u["fit"] = fits[best];
    if (partial) u["partial"] = true;
    updates_.push_back(u);
    return u;
  }

  Options o_;
  OutputErrorOrder layout_;
  std::vector<Candidate> candidates_;
  VectorXd u_past_;
  Index length_ = 0;
  Index k_ = 0, last_update_ = 0;
  std::size_t chosen_ = 0;
  double pending_ = 0, cumulative_ = 0;
  nlohmann::json updates_;
};

class RpemStage final : public bayesid::Stage {
 public:
  RpemStage(Options o, bayesid::Config config) : o_(std::move(o)), config_(std::move(config)) {}

  void check(const bayesid::Model& model, const Dataset& shape) const override {
    const auto* oe = dynamic_cast<const OutputErrorModel*>(&model);
    if (oe == nullptr) config_.fail("", "rpem estimates output-error models: start the pipeline with 'oe(...)'");
    if (shape.inputs() != 1)
      config_.fail("", fmt::format("rpem estimates a one-input output-error model; the run has {} inputs (choose one "
                                   "with --input)",
                                   shape.inputs()));
    if (o_.select == Select::none && oe->orders().size() > 1)
      config_.fail("select", fmt::format("the model is a family of {} orders: choose one with select=bic or oracle (or "
                                         "give oe(nb=.., nf=..))",
                                         oe->orders().size()));
    // The first update scores every order (BIC, the fit) on the samples so far: no fewer
    // than the largest order's ARX regression needs, as online(init) and pem ask.
    const Index need = model.min_samples(shape);
    if (o_.init < need)
      config_.fail("init", fmt::format("init = {} is too small for the model: its largest order needs at least {} "
                                       "samples",
                                       o_.init, need));
  }

  void run(Workspace& ws) const override {
    const Dataset& data = ws.data();
    if (data.samples() < o_.init)
      throw bayesid::DataError(fmt::format("rpem(init={}) needs at least {} samples; the record has {}", o_.init,
                                           o_.init, data.samples()),
                               data.source);
    auto s = stream(ws);
    s->push(ws, data.output(ws.output()));
    s->finish(ws);
  }

  std::unique_ptr<bayesid::StageStream> stream(Workspace& ws) const override {
    check(ws.model(), ws.data());
    return std::make_unique<RpemStream>(o_, ws);
  }

 private:
  Options o_;
  bayesid::Config config_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "rpem",
                "recursive prediction-error method for output-error models (thesis §2.3.2, eq. 2.25–2.26; MATLAB "
                "roe/recursiveOE), with order selection at each update");
  schema.describe(
      "Runs the recursive PEM of every order of the oe model before it, one sample at a time (O(d^2) per sample): "
      "the a priori error eps = y - theta^T phi with phi holding the model's simulated output, the gradient psi = "
      "phi/F, gain P psi/(forget + psi^T P psi), P updated with the forgetting factor `forget` (loss 2.26), steps "
      "that would make F unstable halved (Ljung's stability monitoring). From `init` on, every `every` samples an "
      "update chooses the order: select=bic (N log(V/N) + d log N over the forgetting-weighted loss of the a priori "
      "errors, N the effective number of samples) or oracle (the best impulse-response fit to the truth in force, "
      "PPEM OR). Records 'updates' (k, order, fit, sigma2, seconds, cumulative_seconds) and 'rpem'; theta is the "
      "chosen order's estimate. Streams from `bayesid online`.");
  schema.add(param::real("forget", "forgetting factor gamma of the loss (2.26), in (0, 1]").def(0.998).in(
      Range{0.0, 1.0, true, false}));
  schema.add(param::enumeration("select", {"none", "bic", "oracle"},
                                "order selection over oe(orders=[lo, hi]): none (one order), bic, or oracle")
                 .def_spec("none"));
  schema.add(param::integer("every", "samples between updates (order selection and a record)").def(10).in(
      Range::closed(1, 1000000)));
  schema.add(param::integer("init", "the first update after this many samples").def(300).in(Range::closed(1, 100000000)));
  schema.add(param::real("p0", "initial P = p0·I (the initial parameter covariance)").def(1e4).in(Range::above(0.0)));
  schema.need("model").need("output_error").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    Options o;
    o.forget = c.real("forget");
    o.select_name = c.string("select");
    o.select = o.select_name == "bic" ? Select::bic : o.select_name == "oracle" ? Select::oracle : Select::none;
    o.every = c.integer("every");
    o.init = c.integer("init");
    o.p0 = c.real("p0");
    return std::make_unique<RpemStage>(std::move(o), c);
  });
}

}  // namespace

BAYESID_PLUGIN("rpem", "0.1.0", register_components)
