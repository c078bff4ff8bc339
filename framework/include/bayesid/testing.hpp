// bayesid — the checks a component must pass, for plugin authors' own tests.
//
// `bayesid check KIND SPEC` runs exactly these functions (one implementation), and a
// plugin's doctest cases call them directly:
//
//     #include <bayesid/testing.hpp>
//     TEST_CASE("my kernel conforms") {
//       bayesid::Registry registry;
//       registry.load_file("bayesid_kernel_my.so");
//       auto kernel = registry.create<bayesid::Kernel>(*registry.bind_text("my", bayesid::Kind::kernel));
//       const auto violations = bayesid::testing::check_kernel(*kernel);
//       CHECK_MESSAGE(violations.empty(), bayesid::testing::describe(violations));
//     }
//
// Each check returns the violated properties (empty: all hold), at most one entry per
// property and hyperparameter, the worst case found. What each kind is held to is in
// docs/writing-a-plugin.md §10.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "bayesid/dataset.hpp"
#include "bayesid/interfaces.hpp"

namespace bayesid::testing {

/// One violated property: `property` ("gradient", "psd", ...), the hyperparameter (or
/// parameter, coordinate) it concerns ("" when none), and one line saying what was seen.
struct Violation {
  std::string property;
  std::string hyperparameter;
  std::string message;
};
using Violations = std::vector<Violation>;

/// "property [hyperparameter]: message", one line per violation ("" when none).
[[nodiscard]] std::string describe(const Violations& violations);

// --------------------------------------------------------------- finite differences

/// Central finite differences of f at x: step h·max(1, |x_j|) per coordinate.
[[nodiscard]] Eigen::VectorXd finite_difference(const std::function<double(const Eigen::VectorXd&)>& f,
                                                const Eigen::VectorXd& x, double h = 1e-6);
/// The same inside a box: the step shrinks to stay in [lower, upper], and a coordinate
/// on a bound gets the one-sided second-order formula (−3f(x) + 4f(x±s) − f(x±2s)) / (±2s).
[[nodiscard]] Eigen::VectorXd finite_difference(const std::function<double(const Eigen::VectorXd&)>& f,
                                                const Eigen::VectorXd& x, const Eigen::VectorXd& lower,
                                                const Eigen::VectorXd& upper, double h = 1e-6);
/// The derivative of a matrix-valued function along coordinate j (central, box-aware as above).
[[nodiscard]] Eigen::MatrixXd finite_difference_matrix(
    const std::function<Eigen::MatrixXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& x, Eigen::Index j,
    const Eigen::VectorXd& lower, const Eigen::VectorXd& upper, double h = 1e-6);

/// |a − b| ≤ tolerance, or |a − b| ≤ 1e-5·max(|a|, |b|) (what a correct analytic
/// derivative and a central difference agree to; a wrong factor is far outside).
[[nodiscard]] bool close(double a, double b, double tolerance);
/// The absolute tolerance for a derivative of a function of size |value| at coordinate x
/// by central differences of step 1e-6·max(1, |x|): the rounding error of the difference.
[[nodiscard]] double gradient_tolerance(double value, double x);

// --------------------------------------------------------------- per kind

struct KernelCheckOptions {
  /// Impulse-response lengths n at which K is built.
  std::vector<Eigen::Index> sizes = {1, 2, 5, 20};
  /// Random points inside the box (besides the initial point and the box's corners
  /// and faces), log-uniform for log hyperparameters. Infinite bounds are replaced by
  /// initial·10^±3 for sampling.
  int points = 12;
  std::uint64_t seed = 1;
};
/// A kernel against its interface: hyperparameter names (the rule), boxes and starting
/// values; sizes of K and ∂K; K finite, symmetric and positive semidefinite at sampled
/// points (boundaries included); ∂K/∂η against central differences at interior points;
/// tridiagonal_inverse (where it returns true) consistent with K (T·K = I, log det K)
/// and with ∂K (∂T = −T ∂K T, ∂ log det K = tr(T ∂K)), and sized right.
[[nodiscard]] Violations check_kernel(const Kernel& kernel, const KernelCheckOptions& options = {});

/// A random single-input single-output record (u white Gaussian, y = a short FIR of u
/// plus noise), N rows, seeded — the default data of check_model and check_stage.
[[nodiscard]] Dataset random_record(Eigen::Index rows = 200, std::uint64_t seed = 1);

/// A model against its interface on `data`: dim ≥ 1; 1 ≤ min_samples ≤ N; the
/// regression's sizes; statistics() against the plain product ΦᵀΦ, Φᵀy, yᵀy from
/// regression(); for a model that stacks_outputs (API 9, a record with several outputs)
/// statistics(data, all_outputs) against the stacked rows'; the prior's dimension and a valid K; predict/simulate/impulse_response
/// sized and finite; too few rows (min_samples − 1) refused with a DataError.
[[nodiscard]] Violations check_model(const Model& model, const Dataset& data);

/// An optimizer on standard test functions inside a box: a convex quadratic with its
/// minimum inside, the same with its minimum outside (a solution on the bound),
/// Rosenbrock's valley in [−2, 2]², a half-bounded problem on [0, ∞), each from a fixed
/// start; the result inside the box, near the known minimiser, its value f(x).
[[nodiscard]] Violations check_optimizer(const Optimizer& optimizer);

/// A sampler through the library's driver (mcmc::sample) on analytic targets: a
/// correlated 2-D Gaussian inside a wide box, 2 chains of 20000 draws after 2000 burn-in
/// — draws finite and inside the box, the recorded log density the target's, acceptance
/// in (0, 1], the same seed giving the same chains, half a run resumed from its states
/// (through JSON) giving the whole run, ESS ≥ 200, mean, variances and correlation
/// within five Monte Carlo standard errors for the reported ESS, split-R̂ < 1.1 — and a
/// Gamma(3, 1) scale sampled in log coordinates with its mean within five errors.
[[nodiscard]] Violations check_sampler(const Sampler& sampler, std::uint64_t seed = 1);

/// A stage against its schema's needs/provides: a workspace with `model` on `data`,
/// given what the stage needs ("model", "hyperparameters" (η = the prior's initial
/// values, σ² by least squares), "estimate" (θ by least squares)); after run() what it
/// provides is there, sized and finite ("hyperparameters": η and σ² > 0; "estimate": θ;
/// "model": a model), and every number it put in the result is finite.
[[nodiscard]] Violations check_stage(const Stage& stage, const Schema& schema, std::shared_ptr<const Model> model,
                                     const Dataset& data);

/// A dataset generator: count() ≥ 1 and stable; records 0, 1 and count−1 generated twice
/// (also in another order) identical; u and y finite with matching rows and names; the
/// truth, when given, finite with one column per input.
[[nodiscard]] Violations check_dataset(const DatasetGenerator& generator);

}  // namespace bayesid::testing
