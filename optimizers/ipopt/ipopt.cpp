// The `ipopt` optimizer: Ipopt's primal-dual interior-point method on the box
// lower ≤ x ≤ upper, with the bounds handled natively (no transform), no constraints,
// the exact gradient and a limited-memory (L-BFGS) Hessian approximation. It minimises
// the −2 log marginal likelihood (thesis eq. 4.50/4.58) over boxes such as λ ≥ 0,
// 0 ≤ β ≤ 1, |ρ| ≤ 1 (DESIGN.md §6).
//
// Choices that matter for hyperparameter boxes:
//  - bound_relax_factor = 0: Ipopt's default relaxes every bound by 1e-8, which would
//    evaluate e.g. β = 1 + 1e-8 or λ = −1e-8 (an indefinite kernel). With 0 every
//    evaluation is strictly inside the box.
//  - bound_push = bound_frac = margin (default 1e-6, Ipopt's is 1e-2), so a start near
//    a bound (a multi-start grid point, a warm start) is not pushed far inside.
//    The start is moved inside by exactly Ipopt's rule before the start check below.
//  - Infinite bounds are passed as ±2e19, beyond nlp_lower/upper_bound_inf = ∓1e19.
//  - memory (limited_memory_max_history) defaults to 20, not Ipopt's 6: with at most a
//    few hyperparameters that is full BFGS, and 6 needed 168 iterations instead of 28
//    on the 8-D ill-conditioned test quadratic.
//  - No options file is read (Initialize("")) and nothing is printed (print_level 0,
//    sb = yes).
//
// Failed evaluations: NaN/Inf values or gradients and a thrown bayesid::NumericalError
// make eval_f / eval_grad_f return false, so Ipopt cuts the step back. Any other
// exception stops the run (intermediate_callback returns false) and is rethrown. A
// start at which f or ∇f is not finite is a NumericalError.
//
// eval_f computes f and ∇f together and caches both for the eval_grad_f that follows
// at the same point: a trial point whose gradient fails is then rejected in the line
// search rather than after it was accepted.
//
// Threads: Ipopt 3.11 and Debian's sequential MUMPS (libseq's MPI stub, Fortran SAVE
// state) are not documented thread-safe, so Ipopt's own work runs under one
// process-wide mutex — but the objective, where the time goes (a Cholesky of the
// n×n evidence matrix per evaluation against Ipopt's O(d²) work on a few
// hyperparameters), is evaluated with that lock released: eval_f/eval_grad_f unlock
// it on entry and take it back before returning to Ipopt. Ipopt is single-threaded,
// so the thread in a callback is the one holding the lock. Several studies' workers
// therefore tune in parallel and only queue for Ipopt's bookkeeping (measured in
// docs/studies.md: a 2-worker EB study with ml(optimizer=ipopt)).
#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <bayesid/plugin.hpp>
#include <cmath>
#include <exception>
#include <mutex>
#include <stdexcept>

namespace {

using Eigen::Index;
using Eigen::VectorXd;
using Ipopt::Number;

constexpr double ipopt_infinity = 2e19;  // beyond Ipopt's nlp_{lower,upper}_bound_inf (∓1e19)

// Debian's Ipopt uses the sequential MUMPS, which keeps global state: Ipopt's own
// work runs one solve at a time per process (the objective does not: see above).
std::mutex& ipopt_mutex() {
  static std::mutex m;
  return m;
}

/// Releases the Ipopt lock for the lifetime of this object (an objective evaluation).
class Unlocked {
 public:
  explicit Unlocked(std::unique_lock<std::mutex>* lock) : lock_(lock && lock->owns_lock() ? lock : nullptr) {
    if (lock_) lock_->unlock();
  }
  ~Unlocked() {
    if (lock_) lock_->lock();
  }
  Unlocked(const Unlocked&) = delete;
  Unlocked& operator=(const Unlocked&) = delete;

 private:
  std::unique_lock<std::mutex>* lock_;
};

struct Settings {
  int max_iterations = 500;
  double tol = 1e-10;
  int memory = 20;
  double margin = 1e-6;
  std::string mu_strategy = "adaptive";
};

/// x moved strictly inside the box as Ipopt moves its start (bound_push = bound_frac = m).
VectorXd push_inside(const VectorXd& x0, const VectorXd& lower, const VectorXd& upper, double m) {
  VectorXd x = x0;
  for (Index i = 0; i < x.size(); ++i) {
    const double lo = lower(i), hi = upper(i);
    const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
    if (has_lo && has_hi && lo == hi) {
      x(i) = lo;
      continue;
    }
    double dl = has_lo ? m * std::max(1.0, std::abs(lo)) : 0.0;
    double du = has_hi ? m * std::max(1.0, std::abs(hi)) : 0.0;
    if (has_lo && has_hi) {
      dl = std::min(dl, m * (hi - lo));
      du = std::min(du, m * (hi - lo));
    }
    if (has_lo) x(i) = std::max(x(i), lo + dl);
    if (has_hi) x(i) = std::min(x(i), hi - du);
  }
  return x;
}

std::string describe(Ipopt::ApplicationReturnStatus status) {
  using namespace Ipopt;
  switch (status) {
    case Solve_Succeeded: return "Solve_Succeeded: optimal solution found";
    case Solved_To_Acceptable_Level: return "Solved_To_Acceptable_Level: solved to the acceptable tolerance";
    case Infeasible_Problem_Detected: return "Infeasible_Problem_Detected";
    case Search_Direction_Becomes_Too_Small: return "Search_Direction_Becomes_Too_Small";
    case Diverging_Iterates: return "Diverging_Iterates: the iterates diverge";
    case User_Requested_Stop: return "User_Requested_Stop";
    case Feasible_Point_Found: return "Feasible_Point_Found";
    case Maximum_Iterations_Exceeded: return "Maximum_Iterations_Exceeded";
    case Restoration_Failed: return "Restoration_Failed";
    case Error_In_Step_Computation: return "Error_In_Step_Computation";
    case Maximum_CpuTime_Exceeded: return "Maximum_CpuTime_Exceeded";
    case Not_Enough_Degrees_Of_Freedom: return "Not_Enough_Degrees_Of_Freedom";
    case Invalid_Problem_Definition: return "Invalid_Problem_Definition";
    case Invalid_Option: return "Invalid_Option";
    case Invalid_Number_Detected: return "Invalid_Number_Detected";
    case Unrecoverable_Exception: return "Unrecoverable_Exception";
    case NonIpopt_Exception_Thrown: return "NonIpopt_Exception_Thrown";
    case Insufficient_Memory: return "Insufficient_Memory";
    case Internal_Error: return "Internal_Error";
  }
  return fmt::format("Ipopt status {}", static_cast<int>(status));
}

/// min f(x) s.t. lower ≤ x ≤ upper, as an Ipopt TNLP.
class BoxNlp final : public Ipopt::TNLP {
 public:
  BoxNlp(const bayesid::Objective& objective, VectorXd start) : objective_(objective), start_(std::move(start)) {}

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g, Ipopt::Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = static_cast<Ipopt::Index>(objective_.dim);
    m = 0;
    nnz_jac_g = 0;
    nnz_h_lag = 0;
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Ipopt::Index n, Number* x_l, Number* x_u, Ipopt::Index /*m*/, Number* /*g_l*/,
                       Number* /*g_u*/) override {
    for (Ipopt::Index i = 0; i < n; ++i) {
      const double lo = objective_.lower(i), hi = objective_.upper(i);
      x_l[i] = std::isfinite(lo) ? lo : -ipopt_infinity;
      x_u[i] = std::isfinite(hi) ? hi : ipopt_infinity;
    }
    return true;
  }

  bool get_starting_point(Ipopt::Index n, bool init_x, Number* x, bool init_z, Number* /*z_L*/, Number* /*z_U*/,
                          Ipopt::Index /*m*/, bool init_lambda, Number* /*lambda*/) override {
    if (init_z || init_lambda) return false;  // no warm start of the multipliers
    if (init_x) std::copy_n(start_.data(), n, x);
    return true;
  }

  /// The lock Ipopt runs under, released while the objective is evaluated.
  void set_lock(std::unique_lock<std::mutex>* lock) noexcept { lock_ = lock; }

  bool eval_f(Ipopt::Index n, const Number* x, bool /*new_x*/, Number& obj_value) override {
    const Unlocked unlocked(lock_);
    if (!evaluate(n, x)) return false;
    obj_value = cache_f_;
    return true;
  }

  bool eval_grad_f(Ipopt::Index n, const Number* x, bool /*new_x*/, Number* grad_f) override {
    const Unlocked unlocked(lock_);
    if (!evaluate(n, x)) return false;
    std::copy_n(cache_g_.data(), n, grad_f);
    return true;
  }

  bool eval_g(Ipopt::Index /*n*/, const Number* /*x*/, bool /*new_x*/, Ipopt::Index /*m*/, Number* /*g*/) override {
    return true;
  }

  bool eval_jac_g(Ipopt::Index /*n*/, const Number* /*x*/, bool /*new_x*/, Ipopt::Index /*m*/,
                  Ipopt::Index /*nele_jac*/, Ipopt::Index* /*iRow*/, Ipopt::Index* /*jCol*/,
                  Number* /*values*/) override {
    return true;
  }

  bool intermediate_callback(Ipopt::AlgorithmMode /*mode*/, Ipopt::Index iter, Number /*obj_value*/,
                             Number /*inf_pr*/, Number /*inf_du*/, Number /*mu*/, Number /*d_norm*/,
                             Number /*regularization_size*/, Number /*alpha_du*/, Number /*alpha_pr*/,
                             Ipopt::Index /*ls_trials*/, const Ipopt::IpoptData* /*ip_data*/,
                             Ipopt::IpoptCalculatedQuantities* /*ip_cq*/) override {
    iterations_ = std::max(iterations_, static_cast<int>(iter));
    return !fatal_;
  }

  void finalize_solution(Ipopt::SolverReturn /*status*/, Ipopt::Index n, const Number* x, const Number* /*z_L*/,
                         const Number* /*z_U*/, Ipopt::Index /*m*/, const Number* /*g*/,
                         const Number* /*lambda*/, Number obj_value, const Ipopt::IpoptData* /*ip_data*/,
                         Ipopt::IpoptCalculatedQuantities* /*ip_cq*/) override {
    solution_ = Eigen::Map<const VectorXd>(x, n);
    solution_value_ = obj_value;
    finalized_ = true;
  }

  /// f and ∇f at x into the cache; false for a failed evaluation.
  bool evaluate(Ipopt::Index n, const Number* x) {
    if (fatal_) return false;
    const Eigen::Map<const VectorXd> xv(x, n);
    if (cache_valid_ && cache_x_ == xv) return true;
    cache_valid_ = false;
    try {
      ++evaluations_;
      VectorXd g = VectorXd::Zero(n);
      const double f = objective_.evaluate(xv, &g);
      if (g.size() != n) throw std::logic_error("the objective returned a gradient of the wrong length");
      if (!std::isfinite(f) || !g.allFinite()) {
        last_failure_ = fmt::format("f = {}, |grad f| = {}", f, g.norm());
        return false;
      }
      cache_x_ = xv;
      cache_f_ = f;
      cache_g_ = std::move(g);
      cache_valid_ = true;
      return true;
    } catch (const bayesid::NumericalError& e) {
      last_failure_ = e.what();
      return false;
    } catch (...) {
      fatal_ = std::current_exception();
      return false;
    }
  }

  [[nodiscard]] const std::string& last_failure() const noexcept { return last_failure_; }
  [[nodiscard]] int evaluations() const noexcept { return evaluations_; }
  [[nodiscard]] int iterations() const noexcept { return iterations_; }
  [[nodiscard]] const std::exception_ptr& fatal() const noexcept { return fatal_; }
  [[nodiscard]] bool finalized() const noexcept { return finalized_; }
  [[nodiscard]] const VectorXd& solution() const noexcept { return solution_; }
  [[nodiscard]] double solution_value() const noexcept { return solution_value_; }
  [[nodiscard]] double cached_value() const noexcept { return cache_f_; }

 private:
  const bayesid::Objective& objective_;
  VectorXd start_;
  std::unique_lock<std::mutex>* lock_ = nullptr;
  VectorXd cache_x_, cache_g_;
  double cache_f_ = 0.0;
  bool cache_valid_ = false;
  int evaluations_ = 0;
  int iterations_ = 0;
  std::exception_ptr fatal_;
  std::string last_failure_;
  bool finalized_ = false;
  VectorXd solution_;
  double solution_value_ = 0.0;
};

class IpoptOptimizer final : public bayesid::Optimizer {
 public:
  explicit IpoptOptimizer(Settings settings) : settings_(std::move(settings)) {}

  bayesid::OptimizeResult minimize(const bayesid::Objective& objective, const VectorXd& x0) const override {
    const Index n = objective.dim;
    if (n < 1 || x0.size() != n || objective.lower.size() != n || objective.upper.size() != n || !objective.evaluate)
      throw bayesid::Error(fmt::format("ipopt: inconsistent objective (dim {}, start {}, bounds {} and {})", n,
                                       x0.size(), objective.lower.size(), objective.upper.size()));
    for (Index i = 0; i < n; ++i) {
      const double lo = objective.lower(i), hi = objective.upper(i);
      if (std::isnan(lo) || std::isnan(hi) || lo > hi || lo == HUGE_VAL || hi == -HUGE_VAL)
        throw bayesid::Error(fmt::format("ipopt: invalid bounds [{}, {}] for coordinate {}", lo, hi, i));
    }
    if (!x0.allFinite()) throw bayesid::NumericalError("the start point is not finite", "ipopt");

    const VectorXd start = push_inside(x0, objective.lower, objective.upper, settings_.margin);
    Ipopt::SmartPtr<BoxNlp> nlp = new BoxNlp(objective, start);
    if (!nlp->evaluate(static_cast<Ipopt::Index>(n), start.data())) {
      if (nlp->fatal()) std::rethrow_exception(nlp->fatal());
      throw bayesid::NumericalError("the objective failed at the start point: " + nlp->last_failure(), "ipopt");
    }

    std::unique_lock<std::mutex> lock(ipopt_mutex());
    nlp->set_lock(&lock);
    Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
    Ipopt::SmartPtr<Ipopt::OptionsList> options = app->Options();
    bool ok = options->SetIntegerValue("print_level", 0) && options->SetStringValue("sb", "yes") &&
              options->SetStringValue("print_user_options", "no") &&
              options->SetStringValue("hessian_approximation", "limited-memory") &&
              options->SetIntegerValue("limited_memory_max_history", settings_.memory) &&
              options->SetNumericValue("tol", settings_.tol) &&
              options->SetIntegerValue("max_iter", settings_.max_iterations) &&
              options->SetNumericValue("bound_push", settings_.margin) &&
              options->SetNumericValue("bound_frac", settings_.margin) &&
              options->SetNumericValue("bound_relax_factor", 0.0) &&
              options->SetNumericValue("nlp_lower_bound_inf", -1e19) &&
              options->SetNumericValue("nlp_upper_bound_inf", 1e19) &&
              options->SetStringValue("mu_strategy", settings_.mu_strategy);
    if (!ok) throw bayesid::Error("ipopt: an Ipopt option was refused");
    if (app->Initialize("") != Ipopt::Solve_Succeeded) throw bayesid::Error("ipopt: Ipopt failed to initialise");

    const Ipopt::ApplicationReturnStatus status = app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(GetRawPtr(nlp)));
    if (nlp->fatal()) std::rethrow_exception(nlp->fatal());

    bayesid::OptimizeResult result;
    if (nlp->finalized() && nlp->solution().size() == n && nlp->solution().allFinite() &&
        std::isfinite(nlp->solution_value())) {
      result.x = nlp->solution();
      result.value = nlp->solution_value();
    } else {
      // Ipopt stopped before it had a solution to report: the start is the best we know.
      result.x = start;
      if (!nlp->evaluate(static_cast<Ipopt::Index>(n), start.data()))
        throw bayesid::NumericalError("Ipopt stopped without a solution: " + describe(status), "ipopt");
      result.value = nlp->cached_value();
    }
    result.iterations = nlp->iterations();
    result.evaluations = nlp->evaluations();
    result.converged = status == Ipopt::Solve_Succeeded || status == Ipopt::Solved_To_Acceptable_Level;
    result.iteration_limit = status == Ipopt::Maximum_Iterations_Exceeded;
    result.message = describe(status);
    return result;
  }

 private:
  Settings settings_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::optimizer, "ipopt", "Ipopt interior point on the box, exact gradient, L-BFGS Hessian");
  schema.describe(
      "Minimises f over lower <= x <= upper with Ipopt's primal-dual interior-point method: the bounds are "
      "handled natively (infinite bounds are absent), there are no constraints, the gradient is exact and the "
      "Hessian is a limited-memory quasi-Newton approximation. Bounds are not relaxed (bound_relax_factor 0), so "
      "every evaluation is strictly inside the box; a start on a bound is moved inside by margin*max(1, |bound|) "
      "(at most margin*(hi - lo) on a finite box). Points where the objective is NaN/Inf or raises a numerical "
      "error count as failed evaluations and Ipopt cuts the step back. Converged means Ipopt reported "
      "Solve_Succeeded or Solved_To_Acceptable_Level.");
  schema.add(param::integer("max_iterations", "most interior-point iterations (Ipopt max_iter)")
                 .def(500)
                 .in(Range::closed(1, 1e6)));
  schema.add(param::real("tol", "convergence tolerance on the scaled KKT error (Ipopt tol)")
                 .def(1e-10)
                 .in(Range{0.0, 1.0, true, true}));
  schema.add(param::integer("memory",
                            "L-BFGS memory: correction pairs kept (Ipopt limited_memory_max_history, whose default 6 "
                            "is slow on ill-conditioned problems; 20 is full BFGS for up to 20 hyperparameters)")
                 .def(20)
                 .in(Range::closed(1, 1000)));
  schema.add(param::real("margin", "relative distance of the start from a bound (Ipopt bound_push and bound_frac)")
                 .def(1e-6)
                 .in(Range{0.0, 0.1, true, false}));
  schema.add(param::enumeration("mu_strategy", {"adaptive", "monotone"}, "barrier parameter update (Ipopt mu_strategy)")
                 .def_spec("adaptive"));
  registry.add<Optimizer>(schema, [](const Config& c) -> std::unique_ptr<Optimizer> {
    Settings s;
    s.max_iterations = static_cast<int>(c.integer("max_iterations"));
    s.tol = c.real("tol");
    s.memory = static_cast<int>(c.integer("memory"));
    s.margin = c.real("margin");
    s.mu_strategy = c.string("mu_strategy");
    return std::make_unique<IpoptOptimizer>(s);
  });
}

}  // namespace

BAYESID_PLUGIN("ipopt", "0.1.0", register_components)
