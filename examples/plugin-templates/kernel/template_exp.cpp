// template_exp — an out-of-tree bayesid kernel plugin, written as a template to copy.
//
// The exponential (Ornstein–Uhlenbeck, first-order Matérn) kernel over the lags of an
// impulse response:
//
//     K(i, j) = λ · exp(−|i − j| / ℓ),      i, j = 1..n,   λ ≥ 0,  ℓ > 0.
//
// λ scales the prior variance of every coefficient and ℓ is the correlation length in
// lags. Unlike TC or DC it does not make the impulse response decay: it only says that
// neighbouring coefficients are alike. (It is the correlation factor T of the DC kernel,
// thesis eq. 4.41, on its own, with ρ = exp(−1/ℓ).)
//
// A plugin includes <bayesid/plugin.hpp> only, implements an interface of
// <bayesid/interfaces.hpp>, declares a schema and registers a factory; BAYESID_PLUGIN
// exports the one symbol the registry looks for. See docs/writing-a-plugin.md.
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <algorithm>
#include <cmath>

namespace {  // everything but the BAYESID_PLUGIN entry point stays private to this file

using bayesid::Hyper;

class ExponentialKernel final : public bayesid::Kernel {
 public:
  ExponentialKernel(double ell0, double ell_max) : ell0_(ell0), ell_max_(ell_max) {}

  // η = (λ, ℓ). The boxes are closed; ℓ's lower bound keeps exp(−|i−j|/ℓ) away from
  // 0/0 (below 1e-3 lags K is λI to machine precision anyway). Names follow the rule
  // [a-z][a-z0-9_]* (unique, no '.'). λ is a *magnitude* (a variance of θ): `ml` starts
  // it at multiples of the data's max θ²_LS. ℓ is searched in *log* coordinates over an
  // absolute grid of lags.
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{.name = "lambda", .lower = 0.0, .upper = HUGE_VAL, .initial = 1.0, .log = true, .magnitude = true,
                  .doc = "prior variance λ of each impulse-response coefficient"},
            Hyper{.name = "ell", .lower = 1e-3, .upper = ell_max_, .initial = ell0_, .log = true, .magnitude = false,
                  .doc = "correlation length ℓ of the impulse response, in lags",
                  .grid = {std::min(1.0, ell_max_), std::min(5.0, ell_max_), std::min(20.0, ell_max_)}}};
  }

  void matrix(Eigen::Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    const double lambda = eta(0), ell = eta(1);
    K.resize(n, n);
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < n; ++i) K(i, j) = lambda * std::exp(-lag(i, j) / ell);
  }

  // Analytic derivatives:
  //     ∂K/∂λ = exp(−|i−j|/ℓ),     ∂K/∂ℓ = λ · exp(−|i−j|/ℓ) · |i−j| / ℓ².
  void gradient(Eigen::Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    const double lambda = eta(0), ell = eta(1);
    dK.assign(2, Eigen::MatrixXd(n, n));
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < n; ++i) {
        const double d = lag(i, j), e = std::exp(-d / ell);
        dK[0](i, j) = e;
        dK[1](i, j) = lambda * e * d / (ell * ell);
      }
  }
  // (K⁻¹ is tridiagonal in closed form here — an AR(1) covariance — so this kernel could
  // also override tridiagonal_inverse() for the O(n) fast path; the dense default is
  // always correct, and a template should stay short.)

 private:
  static double lag(Eigen::Index i, Eigen::Index j) { return static_cast<double>(i > j ? i - j : j - i); }

  double ell0_;
  double ell_max_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  // The schema: kind, name, one-line summary, a longer description, and every
  // parameter with its type, default, range and doc line. It drives the spec parser,
  // validation, `bayesid plugins` and canonical printing.
  Schema schema(Kind::kernel, "template_exp", "exponential kernel K(i,j) = λ·exp(−|i−j|/ℓ) (plugin template)");
  schema.describe(
      "The Ornstein–Uhlenbeck (first-order Matérn) covariance over lags: neighbouring impulse-response "
      "coefficients are correlated with correlation exp(−1/ℓ) per lag. Hyperparameters: lambda ≥ 0 (scale) "
      "and ell > 0 (correlation length in lags), tuned by the pipeline; the parameters below only set "
      "ell's starting value and its upper bound. Built out of tree from bayesid's examples/plugin-templates/kernel.");
  schema.add(param::real("ell0", "starting value of the correlation length ℓ (lags) for the optimiser")
                 .def(5.0)
                 .in(Range::above(1e-3)));
  schema.add(param::real("ell_max", "upper bound of ℓ (lags); keeps K away from the rank-one limit λ·11ᵀ")
                 .def(1000.0)
                 .in(Range::above(1e-3)));

  // The factory receives the bound Config: every parameter typed, range-checked and
  // with its default filled in. What the schema cannot express (a relation between two
  // parameters) is checked here; Config::fail throws a SpecError with a caret under the
  // offending value in the user's spec.
  registry.add<Kernel>(schema, [](const Config& c) -> std::unique_ptr<Kernel> {
    const double ell0 = c.real("ell0"), ell_max = c.real("ell_max");
    if (ell0 > ell_max)
      c.fail("ell0", fmt::format("ell0 = {} must not exceed ell_max = {}", ell0, ell_max));
    return std::make_unique<ExponentialKernel>(ell0, ell_max);
  });
}

}  // namespace

// The one exported symbol: plugin name, plugin version, registration function. It also
// records the plugin API this file was compiled against (bayesid::plugin_api_version).
BAYESID_PLUGIN("template_exp", "0.1.0", register_components)
