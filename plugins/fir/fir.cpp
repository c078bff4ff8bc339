// FIR model structure, thesis eq. (2.5) truncated to n lags and the regressor (4.4):
//     y(t) = Σ_{k=1..n} g(k) u(t−k) + e(t),   θ = g  (one block of n per input).
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

namespace {

using bayesid::Dataset;
using Eigen::Index;

enum class Initial { zero, drop };

class FirModel final : public bayesid::Model {
 public:
  FirModel(Index n, Initial ic, std::shared_ptr<const bayesid::Kernel> kernel)
      : n_(n), ic_(ic), kernel_(std::move(kernel)) {}

  Index dim(const Dataset& data) const override { return n_ * data.inputs(); }

  Index min_samples(const Dataset& data) const override {
    // More rows than parameters, so that the least-squares residual has a degree of freedom.
    return (ic_ == Initial::drop ? n_ : 0) + dim(data) + 1;
  }

  bayesid::Regression regression(const Dataset& data, Index output) const override {
    check(data);
    return bayesid::lagged_regression(signals(data), data.y.col(output), first());
  }

  // The shift structure of Φ (DESIGN.md §9): O(N·n + n²) per input pair.
  bayesid::Stats statistics(const Dataset& data, Index output) const override {
    check(data);
    return bayesid::lagged_statistics(signals(data), data.y.col(output), first());
  }

  bayesid::Prior prior(const Dataset& data) const override {
    bayesid::Prior prior;
    for (Index in = 0; in < data.inputs(); ++in)
      prior.add_block(kernel_, n_, data.inputs() == 1 ? std::string() : fmt::format("u{}.", in + 1));
    return prior;
  }

  Eigen::VectorXd predict(const Eigen::VectorXd& theta, const Dataset& data, Index) const override {
    return simulate(theta, data, 0);
  }

  Eigen::VectorXd simulate(const Eigen::VectorXd& theta, const Dataset& data, Index) const override {
    // FIR predictions do not use past outputs: prediction and simulation coincide.
    Eigen::VectorXd y = Eigen::VectorXd::Zero(data.samples());
    for (Index in = 0; in < data.inputs(); ++in)
      for (Index k = 1; k <= n_; ++k) {
        const double g = theta(in * n_ + k - 1);
        for (Index t = k; t < data.samples(); ++t) y(t) += g * data.u(t - k, in);
      }
    return y;
  }

  Eigen::MatrixXd impulse_response(const Eigen::VectorXd& theta, const Dataset& data, Index length) const override {
    Eigen::MatrixXd g = Eigen::MatrixXd::Zero(length, data.inputs());
    const Index m = std::min(length, n_);
    for (Index in = 0; in < data.inputs(); ++in) g.col(in).head(m) = theta.segment(in * n_, m);
    return g;
  }

  Index impulse_length() const override { return n_; }

  // Streaming: a row needs the n samples before it; chunks by the shift structure.
  Index history(const Dataset&) const override { return n_; }

  void append_statistics(const Dataset& buffer, Index origin, Index output, Index first, Index end, double gamma,
                         double weight, bayesid::Stats& stats) const override {
    if (ic_ == Initial::drop) first = std::max(first, n_);  // no rows before sample n
    if (end <= first) return;
    bayesid::lagged_statistics_append(signals(buffer), buffer.y.col(output), first - origin, end - origin, stats, gamma,
                                      weight);
  }

  // g from input i to the output has the units of y / u_i: with u_i ÷ a_i and y ÷ b the
  // block of input i is g ÷ (b / a_i).
  bool theta_scale(const Dataset& data, const Eigen::VectorXd& input_scale, double output_scale,
                   Eigen::VectorXd& factor) const override {
    factor.resize(dim(data));
    for (Index in = 0; in < data.inputs(); ++in) factor.segment(in * n_, n_).setConstant(output_scale / input_scale(in));
    return true;
  }

 private:
  Index first() const { return ic_ == Initial::drop ? n_ : 0; }

  std::vector<bayesid::LaggedSignal> signals(const Dataset& data) const {
    std::vector<bayesid::LaggedSignal> s;
    for (Index in = 0; in < data.inputs(); ++in) s.push_back({data.u.col(in), n_});
    return s;
  }

  void check(const Dataset& data) const {
    if (data.samples() < min_samples(data))
      throw bayesid::DataError(
          fmt::format("fir(n={}) with {} input{} needs at least {} samples{}; the record has {}", n_, data.inputs(),
                      data.inputs() == 1 ? "" : "s", min_samples(data), ic_ == Initial::drop ? " (ic=drop)" : "",
                      data.samples()),
          data.source);
  }

  Index n_;
  Initial ic_;
  std::shared_ptr<const bayesid::Kernel> kernel_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "fir", "FIR model y(t) = Σ_{k=1..n} g(k) u(t−k) + e(t) (thesis eq. 2.5, 4.4)");
  schema.describe(
      "Finite impulse response of length n from each input; θ stacks one block of n coefficients per input. "
      "The prior of each block is `kernel` (its hyperparameters are prefixed u1., u2., ... with several inputs).");
  schema.add(param::integer("n", "impulse-response length (number of lags)").def(50).in(Range::closed(1, 100000)));
  schema.add(param::component("kernel", Kind::kernel, "prior covariance of each impulse response").def_spec("tc"));
  schema.add(param::enumeration("ic", {"zero", "drop"},
                                "initial conditions: zero = inputs before the record are 0 (N rows); "
                                "drop = discard the first n rows (N−n rows, no assumption)")
                 .def_spec("zero"));
  schema.provide("model");
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    return std::make_unique<FirModel>(c.integer("n"), c.string("ic") == "drop" ? Initial::drop : Initial::zero,
                                      c.make<Kernel>("kernel"));
  });
}

}  // namespace

BAYESID_PLUGIN("fir", "0.1.0", register_components)
