// template_fir — an out-of-tree bayesid model plugin, written as a template to copy.
//
// A single-input FIR model with a direct term,
//
//     y(t) = Σ_{k=0..n−1} θ_k u(t−k) + e(t),      θ ~ N(0, K(η)),
//
// i.e. impulse-response lags 0..n−1 (bayesid's own `fir` starts at lag 1). A model says
// how a record becomes a regression Y = Φθ + E (`regression`), what the prior on θ is
// (`prior`, from a kernel), and what θ means (`predict`, `simulate`, `impulse_response`).
// The numerical core does the rest: `ml` tunes η, `eb` gives the posterior.
//
// `statistics()` is not overridden: the default forms Φ and multiplies (O(N·n²)). A
// model with structure (bayesid's fir, arx: shifted signals) overrides it with a fast
// path — `bayesid check model` then compares the two.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>

namespace {

using bayesid::Dataset;
using Eigen::Index;

class DirectFirModel final : public bayesid::Model {
 public:
  DirectFirModel(Index n, std::shared_ptr<const bayesid::Kernel> kernel) : n_(n), kernel_(std::move(kernel)) {}

  Index dim(const Dataset&) const override { return n_; }
  // Rows t = n−1..N−1 have their whole past; one more row than parameters leaves a
  // residual degree of freedom for the noise variance.
  Index min_samples(const Dataset&) const override { return 2 * n_; }

  bayesid::Regression regression(const Dataset& data, Index output) const override {
    check(data);
    const Index rows = data.samples() - (n_ - 1);
    bayesid::Regression r;
    r.phi.resize(rows, n_);
    for (Index t = 0; t < rows; ++t)
      for (Index k = 0; k < n_; ++k) r.phi(t, k) = data.u(t + n_ - 1 - k, 0);
    r.y = data.y.col(output).tail(rows);
    return r;
  }

  bayesid::Prior prior(const Dataset&) const override {
    bayesid::Prior prior;
    prior.add_block(kernel_, n_);
    return prior;
  }

  Eigen::VectorXd predict(const Eigen::VectorXd& theta, const Dataset& data, Index output) const override {
    return simulate(theta, data, output);  // no past outputs: prediction = simulation
  }

  Eigen::VectorXd simulate(const Eigen::VectorXd& theta, const Dataset& data, Index) const override {
    Eigen::VectorXd y = Eigen::VectorXd::Zero(data.samples());
    for (Index t = 0; t < data.samples(); ++t)
      for (Index k = 0; k < n_ && k <= t; ++k) y(t) += theta(k) * data.u(t - k, 0);
    return y;
  }

  // bayesid's impulse responses are g(1..length); with a direct term g(k) = θ_k for
  // k = 1..n−1 (θ_0, the direct term, is lag 0 and not part of it).
  Eigen::MatrixXd impulse_response(const Eigen::VectorXd& theta, const Dataset&, Index length) const override {
    Eigen::MatrixXd g = Eigen::MatrixXd::Zero(length, 1);
    for (Index k = 1; k < n_ && k <= length; ++k) g(k - 1, 0) = theta(k);
    return g;
  }

  Index impulse_length() const override { return std::max<Index>(n_ - 1, 1); }

 private:
  void check(const Dataset& data) const {
    if (data.inputs() != 1)
      throw bayesid::DataError(fmt::format("template_fir takes one input; the record has {}", data.inputs()),
                               data.source);
    if (data.samples() < min_samples(data))
      throw bayesid::DataError(fmt::format("template_fir(n={}) needs at least {} samples; the record has {}", n_,
                                           min_samples(data), data.samples()),
                               data.source);
  }

  Index n_;
  std::shared_ptr<const bayesid::Kernel> kernel_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::model, "template_fir", "FIR model with a direct term y(t) = Σ_{k=0..n−1} θ_k u(t−k) (model template)");
  schema.describe("Single input. θ_0 is the direct feed-through, θ_1..θ_{n−1} the impulse response g(1..n−1). "
                  "Built out of tree from bayesid's examples/plugin-templates/model.");
  schema.add(param::integer("n", "number of coefficients (lags 0..n−1)").def(20).in(Range::closed(1, 10000)));
  schema.add(param::component("kernel", Kind::kernel, "prior covariance of θ").def_spec("tc"));
  schema.provide("model");  // a model element: stages after it may use it
  registry.add<Model>(schema, [](const Config& c) -> std::unique_ptr<Model> {
    return std::make_unique<DirectFirModel>(c.integer("n"), c.make<Kernel>("kernel"));
  });
}

}  // namespace

BAYESID_PLUGIN("template_fir", "0.1.0", register_components)
