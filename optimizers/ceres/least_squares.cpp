// min_x ‖r(x)‖² with ceres::Solver (trust region: Levenberg–Marquardt; dense QR of the
// m × d Jacobian). The residuals and the Jacobian come from the caller (PEM: filtered
// signals, thesis eq. 3.5/3.7), never from differences.
//
// Why a trust region and not a line search: PEM's parameter space has walls (an
// unstable F makes the predictor diverge). An evaluation the caller declines (evaluate
// returns false) is an unsuccessful step for Ceres, which shrinks the region and tries a
// shorter, more gradient-like step — step control that keeps every iterate admissible.
// The same holds for a bayesid::NumericalError thrown by the objective, or a non-finite
// residual. Any other exception stops the run (every later evaluation fails) and is
// rethrown. Ceres keeps only accepted (decreasing) iterates, so its result is the best
// admissible point it evaluated; its cost is ½‖r‖², reported here as ‖r‖².
#include "least_squares.hpp"

#include <ceres/cost_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <fmt/format.h>

#include <bayesid/error.hpp>
#include <cmath>
#include <exception>

namespace bayesid::ceres_lsq {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

struct RunState {
  int evaluations = 0;
  std::exception_ptr fatal;
  VectorXd r;
  MatrixXd J;
};

class Residuals final : public ceres::CostFunction {
 public:
  Residuals(const LeastSquaresObjective& objective, RunState& state) : objective_(objective), state_(state) {
    set_num_residuals(static_cast<int>(objective.residuals));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(objective.dim));
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    if (state_.fatal) return false;
    const Index m = objective_.residuals, d = objective_.dim;
    const VectorXd x = Eigen::Map<const VectorXd>(parameters[0], d);
    const bool want_j = jacobians != nullptr && jacobians[0] != nullptr;
    try {
      ++state_.evaluations;
      state_.r.resize(m);
      if (want_j) state_.J.resize(m, d);
      if (!objective_.evaluate(x, state_.r, want_j ? &state_.J : nullptr)) return false;
      if (state_.r.size() != m || (want_j && (state_.J.rows() != m || state_.J.cols() != d)))
        throw std::logic_error("the least-squares objective returned residuals or a Jacobian of the wrong size");
      if (!state_.r.allFinite() || (want_j && !state_.J.allFinite())) return false;
      Eigen::Map<VectorXd>(residuals, m) = state_.r;
      if (want_j)  // Ceres wants the block row-major
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(jacobians[0], m, d) =
            state_.J;
      return true;
    } catch (const NumericalError&) {
      return false;
    } catch (...) {
      state_.fatal = std::current_exception();
      return false;
    }
  }

 private:
  const LeastSquaresObjective& objective_;
  RunState& state_;
};

}  // namespace

OptimizeResult minimize(const LeastSquaresObjective& objective, const VectorXd& x0, const Settings& settings) {
  const Index m = objective.residuals, d = objective.dim;
  const bool bounded = objective.lower.size() > 0 || objective.upper.size() > 0;
  if (d < 1 || m < 1 || x0.size() != d || !objective.evaluate ||
      (bounded && (objective.lower.size() != d || objective.upper.size() != d)))
    throw Error(fmt::format("ceres: inconsistent least-squares problem (dim {}, residuals {}, start {}, bounds {} and {})",
                            d, m, x0.size(), objective.lower.size(), objective.upper.size()));
  if (!x0.allFinite()) throw NumericalError("the start point is not finite", "ceres");
  VectorXd x = x0;
  if (bounded) {
    if ((objective.lower.array() > objective.upper.array()).any())
      throw Error("ceres: a lower bound lies above its upper bound");
    x = x.cwiseMax(objective.lower).cwiseMin(objective.upper);
  }
  RunState state;
  {
    VectorXd r(m);
    MatrixXd J(m, d);
    bool ok = false;
    try {
      ok = objective.evaluate(x, r, &J);
    } catch (const NumericalError& e) {
      throw NumericalError(std::string("the residuals failed at the start point: ") + e.what(), "ceres");
    }
    if (!ok || r.size() != m || !r.allFinite() || J.rows() != m || J.cols() != d || !J.allFinite())
      throw NumericalError("the residuals or the Jacobian are not admissible or not finite at the start point", "ceres");
  }

  ceres::Problem::Options problem_options;
  ceres::Problem problem(problem_options);  // owns the cost function
  problem.AddResidualBlock(new Residuals(objective, state), nullptr, x.data());
  if (bounded)
    for (Index i = 0; i < d; ++i) {
      if (std::isfinite(objective.lower(i))) problem.SetParameterLowerBound(x.data(), static_cast<int>(i), objective.lower(i));
      if (std::isfinite(objective.upper(i))) problem.SetParameterUpperBound(x.data(), static_cast<int>(i), objective.upper(i));
    }

  ceres::Solver::Options options;
  options.minimizer_type = ceres::TRUST_REGION;
  options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = settings.max_iterations;
  options.function_tolerance = settings.function_tolerance;
  options.gradient_tolerance = settings.gradient_tolerance;
  options.parameter_tolerance = settings.parameter_tolerance;
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  options.num_threads = 1;
  std::string invalid;
  if (!options.IsValid(&invalid)) throw Error("ceres: invalid solver options: " + invalid);
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  if (state.fatal) std::rethrow_exception(state.fatal);

  OptimizeResult result;
  result.x = x;
  result.value = 2.0 * summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size()) - 1;
  result.evaluations = state.evaluations;
  result.converged = summary.termination_type == ceres::CONVERGENCE;
  result.iteration_limit = !result.converged && result.iterations >= settings.max_iterations;
  result.message = summary.message;
  if (!std::isfinite(result.value) || !result.x.allFinite())
    throw NumericalError("the least-squares solver ended at a non-finite point", "ceres");
  return result;
}

}  // namespace bayesid::ceres_lsq
