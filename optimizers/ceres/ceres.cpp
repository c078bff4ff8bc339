// The `ceres` optimizer: Ceres' GradientProblemSolver (L-BFGS directions, Wolfe line
// search) on the unconstrained problem min_z f(T(z)), where T is the smooth map of R^d
// onto the box in box_transform.hpp. This is how the −2 log marginal likelihood
// (thesis eq. 4.50/4.58, "empirical Bayes") is minimised over boxes such as λ ≥ 0,
// 0 ≤ β ≤ 1, |ρ| ≤ 1 with the exact gradient the core provides.
//
// Three safeguards around plain Ceres, each for a failure seen on test problems:
//  1. A step cap. Every map onto a bounded interval flattens out towards the bound, so
//     f(T(z)) has plateaus there on which both Wolfe conditions hold (φ' ≈ 0): a long
//     trial step that lands on a plateau with a lower value is accepted and the iterate
//     is stranded (gradient ≈ 0) far from the minimum. Trial points that move a
//     bounded coordinate by more than max_step in z from the current iterate are
//     therefore refused (a failed evaluation, the objective is not called), and the
//     line search contracts. Free coordinates are not capped.
//  2. A sign-safe function tolerance. Ceres stops when |Δf| < tol·f, which can never
//     hold for f < 0, and −2 log p(Y|η) is often negative. The test |Δf| ≤ tol·|f| is
//     made in an iteration callback instead (Ceres' own function_tolerance is 0).
//  3. Restarts, with a fresh L-BFGS memory, at most `restarts` times and only while
//     they improve: (a) when the line search fails (e.g. every trial step lies beyond
//     a wall of failed evaluations) Ceres gives up with FAILURE, and the run restarts
//     from the best point; (b) when a run ends at a point where a coordinate sits near
//     a bound on the plateau of T while f decreases inwards (the first-order condition
//     of the box problem fails: a start on a bound, or a slow drift onto the plateau),
//     that coordinate is moved 1e-2·max(1, |bound|) inside and the run restarts.
//     The result is always the best point evaluated, with its exact f.
//
// Failed evaluations: a value or gradient that is NaN/Inf, or a bayesid::NumericalError
// thrown by the objective, is reported to Ceres as a failed evaluation (Evaluate
// returns false), so the line search backs off; NaN never reaches the minimiser. Any
// other exception stops the run (every later evaluation fails at once) and is rethrown
// from minimize(). A start at which f or ∇f is not finite is a NumericalError.
#include <ceres/first_order_function.h>
#include <ceres/gradient_problem.h>
#include <ceres/gradient_problem_solver.h>
#include <ceres/iteration_callback.h>
#include <fmt/format.h>

#include <bayesid/plugin.hpp>
#include <cmath>
#include <exception>
#include <optional>
#include <stdexcept>

#include "box_transform.hpp"
#include "least_squares.hpp"

namespace {

using bayesid::box_transform::BoxTransform;
using bayesid::box_transform::Side;
using Eigen::Index;
using Eigen::VectorXd;

struct Settings {
  int max_iterations = 200;
  double gradient_tolerance = 1e-10;
  double function_tolerance = 1e-12;
  double parameter_tolerance = 1e-10;
  int memory = 20;
  double margin = 1e-6;
  double max_step = 5.0;
  int restarts = 3;
};

/// What the evaluations of one minimize() call share.
struct RunState {
  int evaluations = 0;
  std::exception_ptr fatal;
  VectorXd anchor;          ///< the current iterate in z (the line search's base point)
  std::vector<Index> capped;  ///< coordinates whose step is capped (bounded ones)
  double max_step = HUGE_VAL;
  bool has_best = false;
  double best_value = HUGE_VAL;
  VectorXd best_z;
  VectorXd best_gradient;  ///< ∇_x f at best_z (empty when that evaluation had none)
};

/// f(T(z)) and its gradient ∇f(x) ⊙ T'(z), as a Ceres first-order function.
class TransformedObjective final : public ceres::FirstOrderFunction {
 public:
  TransformedObjective(const bayesid::Objective& objective, const BoxTransform& transform, RunState& state)
      : objective_(objective), transform_(transform), state_(state) {}

  bool Evaluate(const double* parameters, double* cost, double* gradient) const override {
    if (state_.fatal) return false;
    const Index n = transform_.dim();
    const Eigen::Map<const VectorXd> z(parameters, n);
    for (const Index i : state_.capped)  // safeguard 1: refuse steps onto a plateau
      if (std::abs(z(i) - state_.anchor(i)) > state_.max_step) return false;
    // The best point is known already (Ceres re-evaluates the start of every run).
    if (state_.has_best && z == state_.best_z && (gradient == nullptr || state_.best_gradient.size() == n)) {
      *cost = state_.best_value;
      if (gradient != nullptr)
        Eigen::Map<VectorXd>(gradient, n) = state_.best_gradient.cwiseProduct(transform_.derivative(z));
      return true;
    }
    const VectorXd x = transform_.to_x(z);
    if (!x.allFinite()) return false;  // exp(z) overflowed
    try {
      ++state_.evaluations;
      double value = 0.0;
      VectorXd g;
      if (gradient != nullptr) {
        g = VectorXd::Zero(n);
        value = objective_.evaluate(x, &g);
        if (g.size() != n) throw std::logic_error("the objective returned a gradient of the wrong length");
        if (!std::isfinite(value) || !g.allFinite()) return false;
        Eigen::Map<VectorXd>(gradient, n) = g.cwiseProduct(transform_.derivative(z));
      } else {
        value = objective_.evaluate(x, nullptr);
        if (!std::isfinite(value)) return false;
      }
      *cost = value;
      if (!state_.has_best || value < state_.best_value) {
        state_.has_best = true;
        state_.best_value = value;
        state_.best_z = z;
        state_.best_gradient = std::move(g);
      }
      return true;
    } catch (const bayesid::NumericalError&) {
      return false;
    } catch (...) {
      state_.fatal = std::current_exception();
      return false;
    }
  }

  int NumParameters() const override { return static_cast<int>(transform_.dim()); }

 private:
  const bayesid::Objective& objective_;
  const BoxTransform& transform_;
  RunState& state_;
};

/// Called at the start of every iteration, after Ceres copied the iterate into `z`
/// (update_state_every_iteration): moves the step-cap anchor and applies the
/// sign-safe function tolerance (safeguard 2).
class Monitor final : public ceres::IterationCallback {
 public:
  Monitor(const VectorXd& z, RunState& state, double function_tolerance)
      : z_(z), state_(state), function_tolerance_(function_tolerance) {}

  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    state_.anchor = z_;
    if (state_.fatal) return ceres::SOLVER_ABORT;
    // Not after iteration 1: that is a steepest-descent step of arbitrary length.
    if (summary.iteration > 1 && summary.step_is_successful &&
        std::abs(summary.cost_change) <= function_tolerance_ * std::abs(summary.cost)) {
      message = fmt::format("Function tolerance reached. |cost_change|/|cost|: {:e} <= {:e}",
                            std::abs(summary.cost_change) / std::abs(summary.cost), function_tolerance_);
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

  std::string message;

 private:
  const VectorXd& z_;
  RunState& state_;
  double function_tolerance_;
};

class CeresOptimizer final : public bayesid::Optimizer {
 public:
  explicit CeresOptimizer(Settings settings) : settings_(settings) {}

  bayesid::OptimizeResult minimize(const bayesid::Objective& objective, const VectorXd& x0) const override {
    const Index n = objective.dim;
    if (n < 1 || x0.size() != n || objective.lower.size() != n || objective.upper.size() != n || !objective.evaluate)
      throw bayesid::Error(fmt::format("ceres: inconsistent objective (dim {}, start {}, bounds {} and {})", n,
                                       x0.size(), objective.lower.size(), objective.upper.size()));
    if (!x0.allFinite()) throw bayesid::NumericalError("the start point is not finite", "ceres");
    std::optional<BoxTransform> made;
    try {
      made.emplace(objective.lower, objective.upper);
    } catch (const std::invalid_argument& e) {
      throw bayesid::Error(std::string("ceres: ") + e.what());
    }
    const BoxTransform& transform = *made;

    // The start, strictly inside the box, and a check that f and ∇f are finite there.
    const VectorXd start = transform.interior(x0, settings_.margin);
    RunState state;
    {
      VectorXd g = VectorXd::Zero(n);
      double f = 0.0;
      ++state.evaluations;
      try {
        f = objective.evaluate(start, &g);
      } catch (const bayesid::NumericalError& e) {
        throw bayesid::NumericalError(std::string("the objective failed at the start point: ") + e.what(), "ceres");
      }
      if (!std::isfinite(f) || g.size() != n || !g.allFinite())
        throw bayesid::NumericalError(
            fmt::format("the objective or its gradient is not finite at the start point (f = {})", f), "ceres");
      state.has_best = true;
      state.best_value = f;
      state.best_z = transform.to_z(start);
      state.best_gradient = g;
    }
    for (Index i = 0; i < n; ++i)
      if (transform[i].side != Side::free) state.capped.push_back(i);
    state.max_step = settings_.max_step;

    // GradientProblem owns its function.
    ceres::GradientProblem problem(new TransformedObjective(objective, transform, state));
    VectorXd z = state.best_z;
    Monitor monitor(z, state, settings_.function_tolerance);

    ceres::GradientProblemSolver::Options options;
    options.line_search_direction_type = ceres::LBFGS;
    options.line_search_type = ceres::WOLFE;
    options.max_lbfgs_rank = settings_.memory;
    options.gradient_tolerance = settings_.gradient_tolerance;
    options.function_tolerance = 0.0;  // safeguard 2: the Monitor applies it
    options.parameter_tolerance = settings_.parameter_tolerance;
    options.logging_type = ceres::SILENT;
    options.minimizer_progress_to_stdout = false;
    options.update_state_every_iteration = true;  // the Monitor reads the iterate from z
    options.callbacks.push_back(&monitor);

    // Safeguard 3: restarts with a fresh L-BFGS memory, from the best point after a
    // failed line search, or from the best point with its stranded coordinates moved
    // inside after a run that ended at a point that is not first-order optimal.
    int iterations = 0, restarts = 0;
    ceres::GradientProblemSolver::Summary summary;
    std::string message, best_message;
    bool best_converged = false;
    VectorXd from = state.best_z;
    while (true) {
      options.max_num_iterations = settings_.max_iterations - iterations;
      std::string invalid;
      if (!options.IsValid(&invalid)) throw bayesid::Error("ceres: invalid solver options: " + invalid);
      const double best_before = state.best_value;
      z = from;
      state.anchor = z;
      monitor.message.clear();
      ceres::Solve(options, problem, z.data(), &summary);
      if (state.fatal) std::rethrow_exception(state.fatal);
      // summary.iterations holds iteration 0 (the start) and one entry per iteration.
      iterations += summary.iterations.empty() ? 0 : static_cast<int>(summary.iterations.size()) - 1;
      message = monitor.message.empty() ? summary.message : monitor.message;
      const bool converged = summary.termination_type == ceres::CONVERGENCE ||
                             (summary.termination_type == ceres::USER_SUCCESS && !monitor.message.empty());
      const bool improved = state.best_value < best_before;
      if (improved || restarts == 0) {
        best_message = message;
        best_converged = converged;
      }
      if (restarts >= settings_.restarts || iterations >= settings_.max_iterations || (restarts > 0 && !improved))
        break;
      from = state.best_z;
      const bool moved = unstrand(transform, state, from);
      if (!moved && !(summary.termination_type == ceres::FAILURE && improved)) break;
      ++restarts;
    }

    bayesid::OptimizeResult result;
    result.x = transform.to_x(state.best_z);
    result.value = state.best_value;
    result.iterations = iterations;
    result.evaluations = state.evaluations;
    result.converged = best_converged;
    result.message = restarts == 0 ? best_message : fmt::format("{} (after {} restarts)", best_message, restarts);
    return result;
  }

  bool solves_least_squares() const override { return true; }

  // least_squares.cpp: Ceres' trust-region solver with the caller's Jacobian.
  bayesid::OptimizeResult minimize_least_squares(const bayesid::LeastSquaresObjective& objective,
                                                 const VectorXd& x0) const override {
    bayesid::ceres_lsq::Settings s;
    s.max_iterations = settings_.max_iterations;
    s.gradient_tolerance = settings_.gradient_tolerance;
    s.function_tolerance = settings_.function_tolerance;
    s.parameter_tolerance = settings_.parameter_tolerance;
    return bayesid::ceres_lsq::minimize(objective, x0, s);
  }

 private:
  /// Move each coordinate that the transform holds at a bound while f decreases
  /// inwards (the first-order condition of the box problem fails there) to
  /// unstrand_distance·max(1, |bound|) inside (at most a quarter of a finite box).
  /// Returns whether any moved.
  static bool unstrand(const BoxTransform& transform, const RunState& state, VectorXd& z) {
    if (state.best_gradient.size() != z.size()) return false;
    const double scale = std::max(1.0, std::abs(state.best_value));
    bool moved = false;
    for (Index i = 0; i < z.size(); ++i) {
      const auto& c = transform[i];
      if (c.side == Side::free || c.side == Side::fixed) continue;
      const double x = c.to_x(z(i)), g = state.best_gradient(i);
      const auto room = [&](double bound) {
        double d = unstrand_distance * std::max(1.0, std::abs(bound));
        if (c.side == Side::both) d = std::min(d, 0.25 * (c.hi - c.lo));
        return d;
      };
      // Near the lower bound with ∂f/∂x < 0, or near the upper one with ∂f/∂x > 0, and a
      // first-order decrease over that distance that is not negligible.
      const bool low = std::isfinite(c.lo) && x - c.lo < room(c.lo) && -g * room(c.lo) > stranded_decrease * scale;
      const bool high = std::isfinite(c.hi) && c.hi - x < room(c.hi) && g * room(c.hi) > stranded_decrease * scale;
      if (low) z(i) = c.to_z(c.lo + room(c.lo));
      if (high) z(i) = c.to_z(c.hi - room(c.hi));
      moved = moved || low || high;
    }
    return moved;
  }

  static constexpr double unstrand_distance = 1e-2;
  static constexpr double stranded_decrease = 1e-8;

  Settings settings_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::optimizer, "ceres", "Ceres L-BFGS with a Wolfe line search over a smooth transform of the box");
  schema.describe(
      "Minimises f(T(z)) over unconstrained z with ceres::GradientProblemSolver (L-BFGS directions, Wolfe line "
      "search), where T maps R^d onto the box coordinate by coordinate: x = z on a free coordinate, "
      "x = lo + exp(z) on [lo, inf) (a search in log scale, natural for the scales lambda and sigma^2), "
      "x = hi - exp(z) on (-inf, hi], and x = lo + (hi - lo)/(1 + exp(-z)) (logistic) on [lo, hi]. "
      "The gradient follows by the chain rule. A start on or outside a bound is first moved inside by "
      "margin*max(1, |bound|) (at most margin*(hi - lo) on a finite box). Points where the objective is NaN/Inf or "
      "raises a numerical error count as failed evaluations and the line search backs off. Trial steps that move a "
      "bounded coordinate by more than max_step in z are refused (the transform flattens towards a bound, and a long "
      "step onto that plateau would strand the iterate). After a failed line search, or at an end point where a "
      "coordinate sits at a bound while f decreases inwards, the run restarts from the best point (that coordinate "
      "moved 1e-2*max(1, |bound|) inside) with a fresh L-BFGS memory, at most `restarts` times and while it "
      "improves. The result is the best point evaluated. Converged means a tolerance was met: gradient, parameter, or |df| <= function_tolerance*|f| "
      "(tested by bayesid: Ceres' own test cannot hold for negative f).\n\n"
      "Least-squares problems (min ||r(x)||^2 with an analytic Jacobian, as the pem stage poses them) go to "
      "ceres::Solver instead: a trust region (Levenberg-Marquardt) "
      "with a dense QR of the Jacobian and Ceres' bound constraints; max_iterations, gradient_tolerance, "
      "function_tolerance (|dcost| <= this * cost) and parameter_tolerance apply to it too. A point the problem "
      "declines (pem: an unstable F) is an unsuccessful step, and the region shrinks.");
  schema.add(param::integer("max_iterations", "most L-BFGS iterations").def(200).in(Range::closed(1, 1e6)));
  schema.add(param::real("gradient_tolerance",
                         "stop when the largest gradient component in z (the transformed coordinates) is below this")
                 .def(1e-10)
                 .in(Range::at_least(0.0)));
  schema.add(param::real("function_tolerance", "stop when the decrease of one iteration is at most this times |f|")
                 .def(1e-12)
                 .in(Range{0.0, 1.0, false, true}));
  schema.add(param::real("parameter_tolerance", "stop when the step |dz| is below this times (|z| + this)")
                 .def(1e-10)
                 .in(Range{0.0, 1.0, false, true}));
  schema.add(param::integer("memory", "L-BFGS memory: the number of correction pairs kept (Ceres' default 20)")
                 .def(20)
                 .in(Range::closed(1, 1000)));
  schema.add(param::real("margin", "relative distance by which a start on a bound is moved inside the box")
                 .def(1e-6)
                 .in(Range{0.0, 0.1, true, false}));
  schema.add(param::real("max_step",
                         "largest change of a bounded coordinate's z (log scale / log-odds) in one iteration")
                 .def(5.0)
                 .in(Range::above(0.0)));
  schema.add(param::integer("restarts", "most restarts (after a failed line search or at a bound with f decreasing inwards)")
                 .def(3)
                 .in(Range::closed(0, 100)));
  registry.add<Optimizer>(schema, [](const Config& c) -> std::unique_ptr<Optimizer> {
    Settings s;
    s.max_iterations = static_cast<int>(c.integer("max_iterations"));
    s.gradient_tolerance = c.real("gradient_tolerance");
    s.function_tolerance = c.real("function_tolerance");
    s.parameter_tolerance = c.real("parameter_tolerance");
    s.memory = static_cast<int>(c.integer("memory"));
    s.margin = c.real("margin");
    s.max_step = c.real("max_step");
    s.restarts = static_cast<int>(c.integer("restarts"));
    return std::make_unique<CeresOptimizer>(s);
  });
}

}  // namespace

BAYESID_PLUGIN("ceres", "0.1.0", register_components)
