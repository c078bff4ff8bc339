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
//  4. Pins. On a finite box the logistic map flattens toward each bound, so a minimum on
//     a bound (or beyond it: a length scale whose evidence still grows at the top of its
//     range) is approached by ever smaller steps in x, a few percent of the remaining gap
//     per iteration. When an accepted iterate has a coordinate within `pin` of the box's
//     width from a bound and ∂f/∂x points outward there, the run stops, that coordinate is
//     held at the bound (where a start on it is moved, the start margin inside)
//     and the rest is minimised from there with a fresh memory. At the end of that run the
//     pin is checked: it holds when the best point is a pinned one with ∂f/∂x pointing
//     outwards. Otherwise (f decreases inwards at the bound, or f is higher there than at
//     the point before the pin: a minimum close to the bound) the coordinate is released —
//     moved inside as in 3(b), or left at that earlier point — never pinned again, and the
//     run goes on. Pins and releases do not count as restarts; each coordinate is pinned at
//     most once.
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
#include <glog/logging.h>

#include <algorithm>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <exception>
#include <limits>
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
  double pin = 1e-3;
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
  VectorXd best_z;         ///< in the current transform's z (NaN after the transform changed)
  VectorXd best_x;
  VectorXd best_gradient;  ///< ∇_x f at best_x (empty when that evaluation had none)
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
        state_.best_x = x;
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
  Monitor(const VectorXd& z, RunState& state, double function_tolerance, double pin)
      : z_(z), state_(state), function_tolerance_(function_tolerance), pin_(pin) {}

  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    state_.anchor = z_;
    if (state_.fatal) return ceres::SOLVER_ABORT;
    // Safeguard 4: a coordinate at the flat end of its logistic map, f decreasing outwards.
    if (pin_ > 0 && transform_ != nullptr && summary.iteration >= 1 && summary.step_is_successful &&
        z_ == state_.best_z && state_.best_gradient.size() == z_.size()) {
      for (Index i = 0; i < z_.size(); ++i) {
        const auto& c = (*transform_)[i];
        if (c.side != Side::both || (*pinnable_)[static_cast<std::size_t>(i)] == 0) continue;
        const double g = state_.best_gradient(i);
        // The fraction of the box between x and the lower bound is s(z), and s(−z) to the upper.
        if (z_(i) > 0 && bayesid::box_transform::logistic(-z_(i)) < pin_ && g < 0) pins.emplace_back(i, 1);
        if (z_(i) < 0 && bayesid::box_transform::logistic(z_(i)) < pin_ && g > 0) pins.emplace_back(i, -1);
      }
      if (!pins.empty()) return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    // Not after iteration 1: that is a steepest-descent step of arbitrary length.
    if (summary.iteration > 1 && summary.step_is_successful &&
        std::abs(summary.cost_change) <= function_tolerance_ * std::abs(summary.cost)) {
      message = fmt::format("Function tolerance reached. |cost_change|/|cost|: {:e} <= {:e}",
                            std::abs(summary.cost_change) / std::abs(summary.cost), function_tolerance_);
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

  /// The run's transform and which coordinates may still be pinned (set before each run).
  void watch(const BoxTransform* transform, const std::vector<int>* pinnable) {
    transform_ = transform;
    pinnable_ = pinnable;
  }

  std::string message;
  std::vector<std::pair<Index, int>> pins;  ///< (coordinate, +1 upper / −1 lower) to pin

 private:
  const VectorXd& z_;
  RunState& state_;
  double function_tolerance_;
  double pin_;
  const BoxTransform* transform_ = nullptr;
  const std::vector<int>* pinnable_ = nullptr;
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
    const BoxTransform& box = *made;

    // The start, strictly inside the box, and a check that f and ∇f are finite there.
    const VectorXd start = box.interior(x0, settings_.margin);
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
      state.best_z = box.to_z(start);
      state.best_x = start;
      state.best_gradient = g;
    }
    state.max_step = settings_.max_step;

    // Safeguard 4's state: pinned[i] = +1 / −1 holds coordinate i at its upper / lower bound;
    // pinnable[i] = 0 once it was pinned (or released).
    std::vector<int> pinned(static_cast<std::size_t>(n), 0), pinnable(static_cast<std::size_t>(n), 1);
    std::optional<BoxTransform> current;  // the box with the pinned coordinates fixed
    const auto rebuild = [&] {
      VectorXd lo = objective.lower, hi = objective.upper;
      for (Index i = 0; i < n; ++i) {
        const int p = pinned[static_cast<std::size_t>(i)];
        if (p == 0) continue;
        // Where a start on that bound is moved (Coordinate::interior, the start margin
        // inside): f is evaluated there as at a start, and a later minimize() from this
        // result (stabilize's rounds, a warm start) does not move it again.
        const auto& c = box[i];
        lo(i) = hi(i) = c.interior(p > 0 ? c.hi : c.lo, settings_.margin);
      }
      current.emplace(lo, hi);
      state.capped.clear();
      for (Index i = 0; i < n; ++i)
        if ((*current)[i].side != Side::free && (*current)[i].side != Side::fixed) state.capped.push_back(i);
      // best_z belonged to the previous map: no evaluation may reuse it.
      state.best_z = VectorXd::Constant(n, std::numeric_limits<double>::quiet_NaN());
    };
    rebuild();
    state.best_z = current->to_z(state.best_x);

    VectorXd z = state.best_z;
    Monitor monitor(z, state, settings_.function_tolerance, settings_.pin);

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
    int iterations = 0, restarts = 0, pins = 0, releases = 0;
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
      monitor.pins.clear();
      monitor.watch(&*current, &pinnable);
      // GradientProblem owns its function; the function reads the current map.
      ceres::GradientProblem problem(new TransformedObjective(objective, *current, state));
      ceres::Solve(options, problem, z.data(), &summary);
      if (state.fatal) std::rethrow_exception(state.fatal);
      // summary.iterations holds iteration 0 (the start) and one entry per iteration.
      iterations += summary.iterations.empty() ? 0 : static_cast<int>(summary.iterations.size()) - 1;
      if (!monitor.pins.empty() && iterations < settings_.max_iterations) {
        // Safeguard 4: hold those coordinates at their bounds and go on from the best point.
        for (const auto& [i, side] : monitor.pins) {
          pinned[static_cast<std::size_t>(i)] = side;
          pinnable[static_cast<std::size_t>(i)] = 0;
        }
        pins += static_cast<int>(monitor.pins.size());
        const VectorXd x = state.best_x;
        rebuild();
        from = current->to_z(x);
        continue;
      }
      message = monitor.message.empty() ? summary.message : monitor.message;
      const bool converged = summary.termination_type == ceres::CONVERGENCE ||
                             (summary.termination_type == ceres::USER_SUCCESS && !monitor.message.empty());
      const bool improved = state.best_value < best_before;
      if (improved || restarts == 0) {
        best_message = message;
        best_converged = converged;
      }
      // The pins' sign check. A pinned coordinate is kept when the best point is a pinned one
      // (its value at the bound) with ∂f/∂x pointing outwards; if ∂f/∂x points inwards it
      // is released and moved inside; if the best point is still one from before the pin
      // (f was higher at the bound: a minimum between), it is released there.
      const bool any_pinned = std::any_of(pinned.begin(), pinned.end(), [](int p) { return p != 0; });
      if (any_pinned && iterations < settings_.max_iterations) {
        VectorXd x = state.best_x;
        bool released = false;
        for (Index i = 0; i < n; ++i) {
          const int p = pinned[static_cast<std::size_t>(i)];
          if (p == 0) continue;
          const bool at_pin = state.best_x(i) == (*current)[i].lo;
          const bool holds = state.best_gradient.size() == n && p * state.best_gradient(i) <= 0;
          if (at_pin && holds) continue;  // at the upper bound ∂f/∂x ≤ 0 holds it there
          pinned[static_cast<std::size_t>(i)] = 0;
          ++releases;
          if (at_pin) {
            const auto& c = box[i];
            x(i) = p > 0 ? c.hi - unstrand_room(c, c.hi) : c.lo + unstrand_room(c, c.lo);
          }
          released = true;
        }
        if (released) {
          rebuild();
          from = current->to_z(x);
          continue;
        }
      }
      if (restarts >= settings_.restarts || iterations >= settings_.max_iterations || (restarts > 0 && !improved))
        break;
      from = current->to_z(state.best_x);
      const bool moved = unstrand(*current, state, from);
      if (!moved && !(summary.termination_type == ceres::FAILURE && improved)) break;
      ++restarts;
    }

    bayesid::OptimizeResult result;
    result.x = state.best_x;
    result.value = state.best_value;
    result.iterations = iterations;
    result.evaluations = state.evaluations;
    result.converged = best_converged;
    result.iteration_limit = !best_converged && iterations >= settings_.max_iterations;
    result.message = best_message;
    if (restarts > 0) result.message += fmt::format(" (after {} restarts)", restarts);
    if (pins > 0 && releases == 0) result.message += fmt::format(" ({} held at a bound)", pins);
    if (releases > 0) result.message += fmt::format(" ({} held at a bound, {} released)", pins, releases);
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
      const auto room = [&](double bound) { return unstrand_room(c, bound); };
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

  /// How far inside `bound` a stranded or released coordinate is moved:
  /// unstrand_distance·max(1, |bound|), at most a quarter of a finite box.
  static double unstrand_room(const bayesid::box_transform::Coordinate& c, double bound) {
    const double d = unstrand_distance * std::max(1.0, std::abs(bound));
    return c.side == Side::both ? std::min(d, 0.25 * (c.hi - c.lo)) : d;
  }

  static constexpr double unstrand_distance = 1e-2;
  static constexpr double stranded_decrease = 1e-8;

  Settings settings_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  // Ceres reports through glog (its line search's "Trying to extract roots from a constant
  // polynomial", say) whatever logging_type says, and glog writes to stderr before any
  // InitGoogleLogging: keep only FATAL, so that stderr carries bayesid's one-line reports.
  // What the solver found reaches the result through its Summary instead.
  FLAGS_minloglevel = google::GLOG_FATAL;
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
      "improves. On a finite box, a coordinate that comes within `pin` of the width of a bound while f decreases "
      "outwards is held there (the logistic map would otherwise approach it by ever smaller steps) and the rest "
      "minimised; it is released if f decreases inwards at the end. The result is the best point evaluated. Converged means a tolerance was met: gradient, parameter, or |df| <= function_tolerance*|f| "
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
  schema.add(param::real("pin", "hold a coordinate at a bound of a finite box when it comes within this fraction of "
                                "the box's width of it with f decreasing outwards (released if f decreases inwards "
                                "at the end); 0: never")
                 .def(1e-3)
                 .in(Range{0.0, 0.1, false, true}));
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
    s.pin = c.real("pin");
    return std::make_unique<CeresOptimizer>(s);
  });
}

}  // namespace

BAYESID_PLUGIN("ceres", "0.1.0", register_components)
