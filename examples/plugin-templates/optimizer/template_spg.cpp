// template_spg — an out-of-tree bayesid optimizer plugin, written as a template to copy.
//
// The spectral projected gradient method (Birgin, Martínez & Raydan 2000) on a box:
//
//     x⁺ = x + t·d,   d = P(x − α∇f(x)) − x,   P the projection onto [lower, upper],
//
// with the Barzilai–Borwein step α = sᵀs / sᵀy and a non-monotone Armijo line search on
// t (the last M values). It needs only f and ∇f, honours the bounds exactly (every
// evaluation is inside the box) and stops when the projected gradient
// ‖P(x − ∇f) − x‖∞ ≤ tol. A non-finite value or gradient at a trial point just shortens
// the step. `bayesid check optimizer template_spg` runs it on standard test functions.
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <deque>

namespace {

using Eigen::VectorXd;

class SpgOptimizer final : public bayesid::Optimizer {
 public:
  SpgOptimizer(int max_iterations, double tol) : max_iterations_(max_iterations), tol_(tol) {}

  bayesid::OptimizeResult minimize(const bayesid::Objective& f, const VectorXd& x0) const override {
    const auto project = [&](const VectorXd& x) { return x.cwiseMax(f.lower).cwiseMin(f.upper); };
    bayesid::OptimizeResult result;
    VectorXd x = project(x0), g(f.dim);
    double fx = f.evaluate(x, &g);
    result.evaluations = 1;
    if (!std::isfinite(fx) || !g.allFinite())
      throw bayesid::NumericalError("the objective or its gradient is not finite at the start", "template_spg");
    std::deque<double> recent{fx};  // the last M values, for the non-monotone test
    double alpha = 1.0 / std::max(1e-12, g.cwiseAbs().maxCoeff());
    int k = 0;
    for (; k < max_iterations_; ++k) {
      const double pg = (project(x - g) - x).cwiseAbs().maxCoeff();
      if (pg <= tol_) {
        result.converged = true;
        result.message = fmt::format("projected gradient {:.3g} ≤ tol", pg);
        break;
      }
      const VectorXd d = project(x - alpha * g) - x;
      const double slope = g.dot(d), reference = *std::max_element(recent.begin(), recent.end());
      double t = 1.0, ft = 0.0;
      VectorXd xt, gt(f.dim);
      for (int back = 0;; ++back) {
        xt = project(x + t * d);
        ft = f.evaluate(xt, &gt);
        ++result.evaluations;
        if (std::isfinite(ft) && gt.allFinite() && ft <= reference + 1e-4 * t * slope) break;
        if (back == 60) {
          result.message = "the line search failed (is the gradient right?)";
          result.x = x;
          result.value = fx;
          result.iterations = k;
          return result;
        }
        t *= 0.5;
      }
      const VectorXd s = xt - x, y = gt - g;
      const double sy = s.dot(y);
      alpha = sy > 0 ? std::clamp(s.squaredNorm() / sy, 1e-12, 1e12) : 1e12;
      x = xt;
      g = gt;
      fx = ft;
      recent.push_back(fx);
      if (recent.size() > 10) recent.pop_front();
    }
    if (!result.converged) {
      result.iteration_limit = true;  // ml then suggests raising max_iterations
      result.message = fmt::format("{} iterations without convergence", k);
    }
    result.x = x;
    result.value = fx;
    result.iterations = k;
    return result;
  }

 private:
  int max_iterations_;
  double tol_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::optimizer, "template_spg", "spectral projected gradient on a box (optimizer template)");
  schema.describe("Barzilai–Borwein steps projected onto the box with a non-monotone Armijo search. Built out of "
                  "tree from bayesid's examples/plugin-templates/optimizer.");
  schema.add(param::integer("max_iterations", "iteration limit").def(20000).in(Range::closed(1, 10000000)));
  schema.add(param::real("tol", "stop when ‖P(x − ∇f) − x‖∞ ≤ tol").def(1e-9).in(Range::above(0.0)));
  registry.add<Optimizer>(schema, [](const Config& c) -> std::unique_ptr<Optimizer> {
    return std::make_unique<SpgOptimizer>(static_cast<int>(c.integer("max_iterations")), c.real("tol"));
  });
}

}  // namespace

BAYESID_PLUGIN("template_spg", "0.1.0", register_components)
