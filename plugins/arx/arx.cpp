// ARX predictor model, thesis eq. (2.11)–(2.13) and (5.3)–(5.6):
//     ŷ(t|t−) = Σ_{k=1..na} w^y(k) y(t−k) + Σ_{k=1..nb} w^u(k) u(t−k),   θ = [w^y; w^u],
// with the forward model G = W^u / (1 − W^y), H = 1 / (1 − W^y) (eq. 5.6).
// Sign convention: φ(t) = [y(t−1..t−na), u(t−1..t−nb)] (the "+" of eq. 2.11 and 5.6;
// eq. 2.13 writes −y, which only flips the sign of w^y).
#include <algorithm>

#include <fmt/format.h>

#include <bayesid/plugin.hpp>

#include "dominant_root.hpp"

namespace {

using bayesid::Dataset;
using Eigen::Index;
using Eigen::VectorXd;

enum class Initial { zero, drop };

class ArxModel final : public bayesid::Model {
 public:
  ArxModel(Index na, Index nb, Initial ic, bool shared, std::shared_ptr<const bayesid::Kernel> ky,
           std::shared_ptr<const bayesid::Kernel> ku, Index horizon)
      : na_(na), nb_(nb), ic_(ic), shared_(shared), ky_(std::move(ky)), ku_(std::move(ku)), horizon_(horizon) {}

  Index dim(const Dataset& data) const override { return na_ + nb_ * data.inputs(); }
  Index min_samples(const Dataset& data) const override { return first() + dim(data) + 1; }

  bayesid::Regression regression(const Dataset& data, Index output) const override {
    check(data);
    return bayesid::lagged_regression(signals(data, output), data.y.col(output), first());
  }

  bayesid::Stats statistics(const Dataset& data, Index output) const override {
    check(data);
    return bayesid::lagged_statistics(signals(data, output), data.y.col(output), first());
  }

  bayesid::Prior prior(const Dataset& data) const override {
    // One kernel shared by both blocks (thesis §5.2: w^y and w^u independent with the
    // same covariance), or one set of hyperparameters per block (y., u. / u1., u2., ...).
    bayesid::Prior prior;
    const Index nu = data.inputs();
    if (shared_) {
      prior.add_block(ky_, na_);
      for (Index i = 0; i < nu; ++i) prior.add_shared_block(0, nb_);
      return prior;
    }
    // na = 0: no w^y block, hence no y.* hyperparameters that nothing would depend on.
    if (na_ > 0) prior.add_block(ky_, na_, "y.");
    for (Index i = 0; i < nu; ++i) prior.add_block(ku_, nb_, nu == 1 ? "u." : fmt::format("u{}.", i + 1));
    return prior;
  }

  // w^y maps y to y (no units); w^u from input i has the units of y / u_i. With one kernel
  // shared by both blocks (shared=true) a single λ covers both, so only a common scale of
  // every signal converts (then θ does not change at all).
  bool theta_scale(const Dataset& data, const VectorXd& input_scale, double output_scale,
                   VectorXd& factor) const override {
    if (shared_ && ((input_scale.array() != output_scale).any())) return false;
    factor.resize(dim(data));
    factor.head(na_).setOnes();
    for (Index i = 0; i < data.inputs(); ++i) factor.segment(na_ + i * nb_, nb_).setConstant(output_scale / input_scale(i));
    return true;
  }

  VectorXd predict(const VectorXd& theta, const Dataset& data, Index output) const override {
    const bayesid::Regression reg = bayesid::lagged_regression(signals(data, output), data.y.col(output), 0);
    return reg.phi * theta;
  }

  VectorXd simulate(const VectorXd& theta, const Dataset& data, Index) const override {
    // ŷ_s(t) = Σ w^y(k) ŷ_s(t−k) + Σ w^u(k) u(t−k): the forward model driven by u alone.
    const Index N = data.samples();
    VectorXd ys = VectorXd::Zero(N);
    for (Index t = 0; t < N; ++t) {
      double acc = 0;
      for (Index k = 1; k <= na_ && k <= t; ++k) acc += theta(k - 1) * ys(t - k);
      for (Index i = 0; i < data.inputs(); ++i)
        for (Index k = 1; k <= nb_ && k <= t; ++k) acc += theta(na_ + i * nb_ + k - 1) * data.u(t - k, i);
      ys(t) = acc;
    }
    return ys;
  }

  Eigen::MatrixXd impulse_response(const VectorXd& theta, const Dataset& data, Index length) const override {
    // g = W^u / (1 − W^y): g(k) = w^u(k) + Σ_{j=1..min(k−1, na)} w^y(j) g(k−j), k ≥ 1.
    Eigen::MatrixXd g = Eigen::MatrixXd::Zero(length, data.inputs());
    for (Index i = 0; i < data.inputs(); ++i)
      for (Index k = 1; k <= length; ++k) {
        double acc = k <= nb_ ? theta(na_ + i * nb_ + k - 1) : 0.0;
        for (Index j = 1; j <= na_ && j < k; ++j) acc += theta(j - 1) * g(k - j - 1, i);
        g(k - 1, i) = acc;
      }
    return g;
  }

  Index impulse_length() const override { return horizon_; }

  // Streaming: a row needs the max(na, nb) samples before it; chunks by the shift
  // structure of [y(t−1..t−na), u(t−1..t−nb)] (lagged_statistics_append), O(m·c + c²)
  // for m rows instead of materialising them.
  Index history(const Dataset&) const override { return std::max(na_, nb_); }

  void append_statistics(const Dataset& buffer, Index origin, Index output, Index first, Index end, double gamma,
                         double weight, bayesid::Stats& stats) const override {
    first = std::max(first, this->first());  // ic=drop: no rows before sample max(na, nb)
    if (end <= first) return;
    bayesid::lagged_statistics_append(signals(buffer, output), buffer.y.col(output), first - origin, end - origin,
                                      stats, gamma, weight);
  }

  void report(const VectorXd& theta, const Dataset& data, nlohmann::json& out) const override {
    const auto vec = [](const VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); };
    out["wy"] = vec(theta.head(na_));
    if (data.inputs() == 1) out["wu"] = vec(theta.segment(na_, nb_));
    else
      for (Index i = 0; i < data.inputs(); ++i)
        out["wu"][data.input_names[static_cast<std::size_t>(i)]] = vec(theta.segment(na_ + i * nb_, nb_));
    // h = 1 / (1 − W^y): h(0) = 1, h(k) = Σ_j w^y(j) h(k−j); reported for k = 1..horizon.
    VectorXd h = VectorXd::Zero(horizon_ + 1);
    h(0) = 1;
    for (Index k = 1; k <= horizon_; ++k)
      for (Index j = 1; j <= na_ && j <= k; ++j) h(k) += theta(j - 1) * h(k - j);
    out["h"] = vec(h.tail(horizon_));
    // Stability of the forward model: the roots of A(z) = z^na − Σ w^y(k) z^(na−k) (eq. 5.7),
    // the dominant one ρ̄ and its gradient ∂ρ̄/∂w^y (dominant_root.hpp). With na = 0,
    // A(z) = 1 has no roots: G = W^u is an FIR and stable (ρ̄ = 0).
    const bayesid_arx::DominantRoot root = bayesid_arx::dominant_root(theta.head(na_), true);
    out["forward_pole_radius"] = root.radius;
    out["dominant_pole"] = root.radius;
    out["dominant_pole_gradient"] = vec(root.gradient);
    out["dominant_pole_smooth"] = root.smooth;
    out["forward_stable"] = root.radius < 1.0;
  }

 private:
  Index first() const { return ic_ == Initial::drop ? std::max(na_, nb_) : 0; }

  std::vector<bayesid::LaggedSignal> signals(const Dataset& data, Index output) const {
    std::vector<bayesid::LaggedSignal> s;
    if (na_ > 0) s.push_back({data.y.col(output), na_});
    for (Index i = 0; i < data.inputs(); ++i) s.push_back({data.u.col(i), nb_});
    return s;
  }

  void check(const Dataset& data) const {
    if (data.samples() < min_samples(data))
      throw bayesid::DataError(fmt::format("arx(na={}, nb={}) with {} input{} needs at least {} samples; the record "
                                           "has {}",
                                           na_, nb_, data.inputs(), data.inputs() == 1 ? "" : "s", min_samples(data),
                                           data.samples()),
                               data.source);
  }

  Index na_, nb_;
  Initial ic_;
  bool shared_;
  std::shared_ptr<const bayesid::Kernel> ky_, ku_;
  Index horizon_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "arx",
                "ARX predictor ŷ(t) = Σ w^y(k) y(t−k) + Σ w^u(k) u(t−k), θ = [w^y; w^u] (thesis eq. 2.11–2.13)");
  schema.describe(
      "The one-step-ahead predictor of y(t) = G(z)u(t) + H(z)e(t) truncated to na output lags and nb input lags. "
      "The result reports w^y, w^u, the forward-model impulse responses g (of G = W^u/(1 − W^y), 'g') and h "
      "(of H = 1/(1 − W^y), 'h', lags 1..horizon; h(0) = 1), and the dominant root ρ̄ = max |roots of "
      "A(z) = z^na − Σ w^y(k) z^(na−k)| ('dominant_pole', also 'forward_pole_radius'; eq. 5.6–5.7: the forward "
      "model is stable, 'forward_stable', when it is below 1; 0 for na = 0) with its gradient ∂ρ̄/∂w^y "
      "('dominant_pole_gradient', eigenvalue perturbation; 'dominant_pole_smooth' is false where ρ̄ has a kink).");
  schema.add(param::integer("na", "number of output lags (length of w^y); 0 gives an FIR model").def(30).in(
      Range::closed(0, 100000)));
  schema.add(param::integer("nb", "number of input lags per input (length of w^u)").def(30).in(Range::closed(1, 100000)));
  schema.add(param::component("kernel", Kind::kernel, "prior covariance of w^y (and of w^u unless kernel_u is given)")
                 .def_spec("tc"));
  schema.add(param::component("kernel_u", Kind::kernel, "prior covariance of w^u (default: the same kernel type as w^y)")
                 .opt());
  schema.add(param::enumeration("prior", {"separate", "shared"},
                                "separate: w^y and w^u have their own hyperparameters (y.*, u.*); shared: one set "
                                "for both blocks, as in thesis §5.2 (needs no kernel_u)")
                 .def_spec("separate"));
  schema.add(param::enumeration("ic", {"zero", "drop"},
                                "initial conditions: zero = signals before the record are 0; drop = discard the "
                                "first max(na, nb) rows")
                 .def_spec("zero"));
  schema.add(param::integer("horizon", "length of the reported forward impulse responses g and h").def(100).in(
      Range::closed(1, 1000000)));
  schema.provide("model");
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    const bool shared = c.string("prior") == "shared";
    if (shared && c.has("kernel_u")) c.fail("kernel_u", "prior=shared uses one kernel for both blocks; drop kernel_u");
    if (c.integer("na") == 0 && shared) c.fail("prior", "with na=0 there is no w^y block to share a kernel with");
    auto ky = c.make<Kernel>("kernel");
    std::shared_ptr<const Kernel> ku = c.has("kernel_u") ? c.make<Kernel>("kernel_u") : c.make<Kernel>("kernel");
    return std::make_unique<ArxModel>(c.integer("na"), c.integer("nb"),
                                      c.string("ic") == "drop" ? Initial::drop : Initial::zero, shared, std::move(ky),
                                      std::move(ku), c.integer("horizon"));
  });
}

}  // namespace

BAYESID_PLUGIN("arx", "0.1.0", register_components)
