// bayesid — the interfaces a plugin implements, one per component kind.
//
// Each interface has an out-of-line destructor in libbayesid.so (its key function),
// so vtables and type_info live in the framework and cross plugin boundaries safely.
#pragma once

#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "bayesid/core.hpp"
#include "bayesid/dataset.hpp"
#include "bayesid/schema.hpp"

namespace bayesid {

// ---------------------------------------------------------------- kernel

/// K(η)⁻¹ when it is tridiagonal in closed form (TC, DC, diag: DESIGN.md §9), with
/// log det K and the derivatives of all three with respect to each hyperparameter.
struct TridiagonalInverse {
  Eigen::VectorXd diag;  ///< n: (K⁻¹)_{ii}
  Eigen::VectorXd sub;   ///< n−1: (K⁻¹)_{i+1,i}
  double logdet = 0.0;   ///< log det K
  std::vector<Eigen::VectorXd> ddiag;  ///< ∂diag/∂η_j, one per hyperparameter
  std::vector<Eigen::VectorXd> dsub;   ///< ∂sub/∂η_j
  Eigen::VectorXd dlogdet;             ///< ∂ log det K / ∂η_j

  /// The range check every closed form should pass before a kernel returns true:
  /// everything finite, every magnitude ≤ max_magnitude and every diagonal entry
  /// ≥ 1/max_magnitude. The core multiplies these entries by σ², adds R, factorises
  /// and forms products with the derivatives, so 1e150 leaves ample headroom.
  [[nodiscard]] bool representable(double max_magnitude = 1e150) const;
};

/// A prior covariance for an impulse response of length n: K(η) ∈ R^{n×n}.
class Kernel {
 public:
  virtual ~Kernel();
  /// The hyperparameters η, in order, with their boxes and starting values.
  [[nodiscard]] virtual std::vector<Hyper> hyperparameters() const = 0;
  /// K(η) for lags 1..n (entry (i, j) is the covariance of g(i+1), g(j+1)).
  virtual void matrix(Eigen::Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const = 0;
  /// ∂K/∂η_j for every hyperparameter (dK is resized to hyperparameters().size()).
  virtual void gradient(Eigen::Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const = 0;
  /// Optional structure: fill `out` and return true when K(η)⁻¹ is tridiagonal in
  /// closed form and K(η) is nonsingular at this η. The default returns false; the
  /// core then takes the generic (dense Cholesky) path, which every kernel has.
  virtual bool tridiagonal_inverse(Eigen::Index n, const Eigen::VectorXd& eta, TridiagonalInverse& out) const;
};

// ---------------------------------------------------------------- model

/// A model structure: how data become a linear regression Y = Φθ + E, the prior
/// on θ, and what θ means (impulse responses, predictions, simulations).
///
/// Plugin API 5 (docs/architecture.md, "Several outputs, means, hyperparameters in the
/// regressors"): a model may say that all outputs share Φ and the prior (shares_outputs:
/// the pipeline then runs one workspace over every output, output() == all_outputs) or,
/// API 9, that one θ serves every output through its own Φ_k (stacks_outputs), may
/// give the data a mean through Regression::psi and Prior::set_mean, may let η enter
/// the regressors (statistics_at; API 7: and their rows, regression_at), and need not
/// have an impulse response.
class Model {
 public:
  /// The `output` of a model that shares_outputs(): every output at once.
  static constexpr Eigen::Index all_outputs = -1;
  virtual ~Model();
  /// dim θ for this record.
  [[nodiscard]] virtual Eigen::Index dim(const Dataset& data) const = 0;
  /// The fewest rows this model can be estimated from.
  [[nodiscard]] virtual Eigen::Index min_samples(const Dataset& data) const = 0;
  /// The materialised regression for output column `output`.
  [[nodiscard]] virtual Regression regression(const Dataset& data, Eigen::Index output) const = 0;
  /// Sufficient statistics for output `output`. The default forms Φ and multiplies;
  /// structured models (FIR, ARX) override it with their fast path. For all_outputs (a
  /// model that shares_outputs) the default stacks regression(data, k) of every output
  /// k into one Stats with outputs() == data.outputs() (Φ of output 0; the others must
  /// be the same) and the mean regressors of each; for a model that stacks_outputs, the
  /// one-output statistics of the stacked rows: R = Σ_k Φ_kᵀΦ_k, r = Σ_k Φ_kᵀy_k,
  /// yy = Σ_k y_kᵀy_k, n = N·m.
  [[nodiscard]] virtual Stats statistics(const Dataset& data, Eigen::Index output) const;
  /// Whether every output has the same Φ and prior (thesis eq. 6.25–6.29, φ(x)ᵀ ⊗ I):
  /// θ of the workspace then stacks θ_1..θ_m (dim(data) each), predict(θ_k, data, k) and
  /// simulate(θ_k, data, k) take output k's part. Default: false (one workspace per output).
  [[nodiscard]] virtual bool shares_outputs(const Dataset& data) const;
  /// Whether ONE θ serves every output through that output's own regressors (plugin API
  /// 9; thesis eq. 6.22–6.24: the RBD model's π is the robot's, the same for the six
  /// components of the wrench): y_k = Φ_kθ + e_k with Φ_k = regression(data, k).phi and one
  /// σ². The pipeline then runs one workspace over every output (output() == all_outputs)
  /// whose statistics are those of the stacked regression [Φ_1; …; Φ_m]θ = [y_1; …; y_m]
  /// (one output, n = N·m rows: the default statistics(data, all_outputs) sums them), θ of
  /// the workspace has dim(data) entries, and predict(θ, data, k) is output k's prediction.
  /// No prior mean (Regression::psi) in this form. Default: false.
  [[nodiscard]] virtual bool stacks_outputs(const Dataset& data) const;
  /// Whether Φ depends on hyperparameters of the prior (the random features' width τ,
  /// added with Prior::add_hyperparameters). Default: false.
  [[nodiscard]] virtual bool regressors_depend_on_hyperparameters() const;
  /// The statistics at η and, when `derivatives` is non-null, ∂Stats/∂η_j for every j
  /// (resized to the prior's hyper_count(); a default-constructed Stats, dim 0, where Φ
  /// does not depend on η_j): the directions MarginalLikelihood::evaluate(…, directions,
  /// …) takes. statistics(data, output) must equal this at prior(data).initial(). The
  /// default returns statistics(data, output) and no derivatives.
  [[nodiscard]] virtual Stats statistics_at(const Dataset& data, Eigen::Index output, const Eigen::VectorXd& eta,
                                            std::vector<Stats>* derivatives) const;
  /// The statistics at η and the rows behind them with ∂Φ/∂η_j (RowDirections, plugin API 13),
  /// for a model whose unweighted rows depend on η: `ml`'s gradient through Φ then costs one
  /// N × c × c product for every moving η_j together (MarginalLikelihood::evaluate with rows)
  /// instead of one ∂Stats/∂η_j each — the derivative-free features' many filter coefficients.
  /// `stats` must equal statistics_at(data, output, eta, nullptr). Return false (the default:
  /// nothing is written) where the model does not offer it; `ml` then asks statistics_at for
  /// ∂Stats/∂η_j.
  [[nodiscard]] virtual bool rows_at(const Dataset& data, Eigen::Index output, const Eigen::VectorXd& eta,
                                     Stats& stats, RowDirections& rows) const;
  /// The regression of output `output` (0-based) at η: Φ(η), y and the mean regressors Ψ
  /// (plugin API 7). What `rls` updates sample by sample and what validation predicts
  /// with (Φ(η̂)θ̂ + Ψβ(η̂)) for a model whose regressors depend on η; such a model is taken
  /// to have no output feedback (a static map of its inputs and their past, as the random
  /// features are), so its simulation is that prediction. regression(data, output) must
  /// equal this at prior(data).initial(). The default returns regression(data, output).
  [[nodiscard]] virtual Regression regression_at(const Dataset& data, Eigen::Index output,
                                                 const Eigen::VectorXd& eta) const;
  /// Per-output divisors s_1..s_m of the model's own outputs (plugin API 12): the model is
  /// one of y_k/s_k, and every regression, statistic and prior it gives reads y_k/s_k (its
  /// regressors of output k, Φ_k and the mean's Ψ_k, divided by s_k where they carry y_k's
  /// units, as an RBD regressor does). A stage that reads the record's outputs itself beside
  /// the model's rows (rls) divides them the same way and reports errors in the record's units
  /// (× s_k); predict() and simulate() give the record's units. Empty (the default): none.
  [[nodiscard]] virtual Eigen::VectorXd output_scales(const Dataset& data) const;
  /// The prior on θ.
  [[nodiscard]] virtual Prior prior(const Dataset& data) const = 0;
  /// One-step-ahead predictions of output `output` over `data` (length N).
  [[nodiscard]] virtual Eigen::VectorXd predict(const Eigen::VectorXd& theta, const Dataset& data,
                                                Eigen::Index output) const = 0;
  /// Simulated output (inputs only, zero initial state) of output `output` (length N).
  [[nodiscard]] virtual Eigen::VectorXd simulate(const Eigen::VectorXd& theta, const Dataset& data,
                                                 Eigen::Index output) const = 0;
  /// Impulse response from each input to the output, lags 1..length (length × nu).
  /// Default (a model without one, impulse_length() == 0): throws DataError.
  [[nodiscard]] virtual Eigen::MatrixXd impulse_response(const Eigen::VectorXd& theta, const Dataset& data,
                                                         Eigen::Index length) const;
  /// The natural impulse-response length of this model (FIR: n); 0 (the default): the
  /// model has no impulse response (the static maps of thesis ch. 6), so the pipeline
  /// publishes no "g" and refuses a truth.
  [[nodiscard]] virtual Eigen::Index impulse_length() const;
  /// Model-specific result fields (ARX: w^y, w^u, h, ...). Default: nothing.
  virtual void report(const Eigen::VectorXd& theta, const Dataset& data, nlohmann::json& out) const;
  /// Scale normalisation (docs/algorithms.md, "Scale invariance"). The pipeline runs the
  /// stages on the record with input i divided by input_scale(i) and the output by
  /// output_scale. Fill `factor` (dim θ) so that θ of the original record is factor ∘ θ of
  /// the normalised one, and return true; return false when θ does not convert that way
  /// for these scales (the pipeline then tries one common scale for every signal, then
  /// none). Each block of the prior must get a single factor (its scale hyperparameters
  /// then convert by its square). Default: false, the record is not normalised.
  virtual bool theta_scale(const Dataset& data, const Eigen::VectorXd& input_scale, double output_scale,
                           Eigen::VectorXd& factor) const;

  // Streaming (docs/architecture.md, "Streaming"): statistics grown a chunk at a time.
  //
  // A stream keeps a buffer of recent samples: `buffer` row j is sample origin + j of the
  // stream (samples before the stream are 0, as in statistics()). The caller guarantees
  // origin = 0 or origin ≤ first − history(buffer).

  /// How many past samples one regression row needs (FIR: n; ARX: max(na, nb)), so that a
  /// stream can keep a bounded buffer; −1 (the default): the whole record.
  [[nodiscard]] virtual Eigen::Index history(const Dataset& data) const;
  /// Add the rows of samples t = first..end−1 of output `output` to `stats`, row t with
  /// weight `weight`·γ^{end−1−t}; weight < 0 removes rows added before with |weight|
  /// (windows). Samples without a row (ic=drop's first n) add nothing. The default
  /// materialises them (stream_rows below, O(buffer·c + m·c²)); FIR overrides it with
  /// the shift structure (lagged_statistics_append, O(m·c + c²)).
  virtual void append_statistics(const Dataset& buffer, Eigen::Index origin, Eigen::Index output, Eigen::Index first,
                                 Eigen::Index end, double gamma, double weight, Stats& stats) const;
};

/// The regression rows of samples first..end−1 of a stream's buffer (see Model's streaming
/// functions): the last rows of model.regression() over the buffer's samples before end.
/// Needs origin = 0 or origin ≤ first − model.history(buffer).
[[nodiscard]] Regression stream_rows(const Model& model, const Dataset& buffer, Eigen::Index origin, Eigen::Index output,
                                     Eigen::Index first, Eigen::Index end);

// ---------------------------------------------------------------- optimizer

/// A smooth objective over a box, with optional gradient.
struct Objective {
  Eigen::Index dim = 0;
  /// f(x); when `gradient` is non-null it must be filled with ∇f(x). A NumericalError marks x
  /// as a failed evaluation (the optimiser steps back); any other exception ends the run and
  /// propagates out of Optimizer::minimize (`ml` stops a run that joins an earlier one's descent so).
  std::function<double(const Eigen::VectorXd& x, Eigen::VectorXd* gradient)> evaluate;
  Eigen::VectorXd lower;  ///< may hold -inf
  Eigen::VectorXd upper;  ///< may hold +inf
};

struct OptimizeResult {
  Eigen::VectorXd x;
  double value = 0.0;
  int iterations = 0;
  int evaluations = 0;
  bool converged = false;
  /// The run stopped because it used its iteration limit (plugin API 9): `ml` then says
  /// which setting to raise instead of suspecting the gradient.
  bool iteration_limit = false;
  std::string message;
};

/// A nonlinear least-squares problem min_x ‖r(x)‖² over a box, with the Jacobian
/// J = ∂r/∂x (m × dim) when asked for (PEM's criterion, thesis eq. 2.22, with ψ = −Jᵀ).
struct LeastSquaresObjective {
  Eigen::Index residuals = 0;  ///< m
  Eigen::Index dim = 0;
  /// Fill r(x) (length m) and, when `jacobian` is non-null, J(x) (m × dim). Return false
  /// where x is not admissible (PEM: an unstable F): the solver treats it as a failed
  /// step and shortens the step (a trust region, no line through the point).
  std::function<bool(const Eigen::VectorXd& x, Eigen::VectorXd& r, Eigen::MatrixXd* jacobian)> evaluate;
  Eigen::VectorXd lower;  ///< dim, may hold −inf; empty: unbounded
  Eigen::VectorXd upper;  ///< dim, may hold +inf; empty: unbounded
};

class Optimizer {
 public:
  virtual ~Optimizer();
  [[nodiscard]] virtual OptimizeResult minimize(const Objective& objective, const Eigen::VectorXd& x0) const = 0;
  /// Whether minimize_least_squares is implemented (stages check it before any work).
  [[nodiscard]] virtual bool solves_least_squares() const;
  /// min ‖r(x)‖² from x0 (admissible). OptimizeResult::value is ‖r(x)‖² at the result x
  /// (the best admissible point evaluated). The default throws PluginError: "this
  /// optimizer does not solve least-squares problems".
  [[nodiscard]] virtual OptimizeResult minimize_least_squares(const LeastSquaresObjective& objective,
                                                              const Eigen::VectorXd& x0) const;
};

// ---------------------------------------------------------------- sampler
//
// A sampler plugin is a Markov transition kernel and its adaptation, nothing more:
// `start` builds a state at a point, `advance` moves it on. Everything around the
// kernel — several chains, log coordinates with their Jacobian, chain length and
// burn-in by Raftery–Lewis, ESS, R̂, resuming — is one implementation in the library
// (bayesid/mcmc.hpp: `sample`, `extend`), shared by every sampler and every stage.

/// An unnormalised log density over a box, in natural coordinates.
struct Target {
  Eigen::Index dim = 0;
  /// log p(x) up to a constant; −inf (or NaN) where p(x) = 0. Never called outside the box.
  std::function<double(const Eigen::VectorXd& x)> log_density;
  Eigen::VectorXd lower;  ///< dim; may hold −inf
  Eigen::VectorXd upper;  ///< dim; may hold +inf
  /// Coordinate names for diagnostics (empty: x1, x2, ...).
  std::vector<std::string> names;
  /// Per coordinate: sample log x_j instead of x_j (a scale: λ, c; needs lower_j ≥ 0).
  /// The library transforms the target and adds the Jacobian Σ log x_j, so the draws
  /// still follow p(x). Empty: none.
  std::vector<bool> log;
  /// The mode, when the caller knows it (EB: η̂ from ml).
  std::optional<Eigen::VectorXd> mode;
  /// A covariance that describes the target's scale near the mode, in natural
  /// coordinates: the inverse Hessian of −log p at the mode, an asymptotic covariance.
  /// Absent: samplers take the library's finite-difference Hessian (mcmc.hpp).
  std::optional<Eigen::MatrixXd> covariance;
};

/// The running mean and covariance of the points a chain visited (the recursion of
/// Haario et al. (2001), thesis eq. 3.15, without s_d and ε: mcmc.cpp applies those).
struct RunningMoments {
  long count = 0;
  Eigen::VectorXd mean;        ///< x̄_t
  Eigen::MatrixXd covariance;  ///< C_t = 1/(t−1) Σ (x_i − x̄_t)(x_i − x̄_t)ᵀ (zero while t < 2)
  void add(const Eigen::VectorXd& x);
};

/// Everything a chain needs to go on exactly where it stopped: a chain resumed from a
/// state (also after to_json / from_json) continues with the very draws it would have
/// made. All in the sampler's coordinates (log coordinates where Target::log says so).
struct SamplerState {
  Eigen::VectorXd x;           ///< the current point
  double log_density = 0.0;    ///< the sampling target's log density at x
  Eigen::MatrixXd proposal;    ///< the initial proposal covariance Π₀ (before scaling)
  double log_scale = 0.0;      ///< log s: proposals are N(x, s·Π)
  RunningMoments moments;      ///< adaptation: the chain's history (AM)
  long steps = 0;              ///< transitions made
  long accepted = 0;           ///< of which accepted
  std::mt19937_64 rng;         ///< the chain's own engine
  nlohmann::json extra = nlohmann::json::object();  ///< a sampler's own numbers

  [[nodiscard]] nlohmann::json to_json() const;
  /// Throws DataError on a malformed object.
  [[nodiscard]] static SamplerState from_json(const nlohmann::json& j);
};

class Sampler {
 public:
  virtual ~Sampler();
  /// A fresh state at x0 (inside the box, finite log density) for `target`, already in
  /// sampling coordinates; its engine seeded with `seed`.
  [[nodiscard]] virtual SamplerState start(const Target& target, const Eigen::VectorXd& x0, std::uint64_t seed) const = 0;
  /// draws.rows() transitions from `state`: row i of `draws` and entry i of
  /// `log_density` receive the state after transition i. `burn_in` says whether these
  /// transitions belong to the burn-in (a sampler may freeze its adaptation after it).
  /// Every random number comes from state.rng.
  virtual void advance(const Target& target, SamplerState& state, Eigen::Ref<Eigen::MatrixXd> draws,
                       Eigen::Ref<Eigen::VectorXd> log_density, bool burn_in) const = 0;
};

/// One chain's kept draws (after burn-in and thinning), in natural coordinates.
struct Chain {
  Eigen::MatrixXd draws;        ///< kept × dim
  Eigen::VectorXd log_density;  ///< log p at each kept draw (the stated target, natural coordinates)
  long burn_in = 0;             ///< transitions discarded at the start
  long thin = 1;                ///< every thin-th transition after burn-in is kept
  long transitions = 0;         ///< transitions after burn-in
  long accepted = 0;            ///< of which accepted
  double acceptance = 0.0;      ///< accepted / transitions
  SamplerState state;           ///< where the chain stands: extend() resumes from here
};

// ---------------------------------------------------------------- uncertainty

/// What an estimate knows about its own uncertainty in impulse-response space (thesis
/// §3.4): the stage that made the estimate (pem, eb, fbs) leaves one on the workspace,
/// and the `confidence` stage asks it for the α-level particle set S_α. Everything is in
/// the units of Workspace::data() (the normalised record); the confidence stage converts
/// to the user's units with Workspace::scaling.
class ImpulseUncertainty {
 public:
  virtual ~ImpulseUncertainty();
  /// The set constructions this estimate supports (pem: "asymp", "lik"; eb: "eb";
  /// fbs: "fbs"); the first is the default of `confidence(method=auto)`.
  [[nodiscard]] virtual std::vector<std::string> methods() const = 0;
  /// `count` particles of the α-level set S_α built by `method`, each column one impulse
  /// response of lags 1..length with the inputs stacked (length·nu rows, input 0 first).
  /// Draws from `rng` only. Records the construction's figures (acceptance, ESS, how
  /// many draws were rejected as unstable or outside the ellipsoid, ...) in `diagnostics`.
  /// Throws SpecError-free errors only: NumericalError when the set cannot be built.
  [[nodiscard]] virtual Eigen::MatrixXd particles(const std::string& method, double alpha, Eigen::Index count,
                                                  Eigen::Index length, std::mt19937_64& rng,
                                                  nlohmann::json& diagnostics) const = 0;
};

// ---------------------------------------------------------------- output-error structure

/// The orders of one output-error model ŷ(t|θ) = B(q)/F(q) u(t) (thesis eq. 3.1, H = 1):
/// B(q) = b₁q^{−nk} + … + b_nb q^{−nk−nb+1}, F(q) = 1 + f₁q^{−1} + … + f_nf q^{−nf}.
struct OutputErrorOrder {
  Eigen::Index nb = 0;
  Eigen::Index nf = 0;
  Eigen::Index nk = 1;
};

/// What a model with output-error structure (plugins/oe) tells the stage that estimates
/// it (pem) besides the Model interface. A Model implements this too; the stage finds it
/// with dynamic_cast (the type's key function lives in libbayesid, so the cast works
/// across plugins). θ = [b(1..NB); f(1..NF)] with NB, NF the largest orders of the
/// family: an order (nb, nf) uses b(1..nb), f(1..nf) and holds the rest at zero, which is
/// the same transfer function — so every order of the family is one θ of the model.
class OutputErrorModel {
 public:
  virtual ~OutputErrorModel();
  /// The candidate orders (one for `oe(nb, nf)`, lo..hi for `oe(orders=[lo, hi])`).
  [[nodiscard]] virtual std::vector<OutputErrorOrder> orders() const = 0;
  /// NB and NF (the layout of θ) and the common delay nk.
  [[nodiscard]] virtual OutputErrorOrder layout() const = 0;
};

// ---------------------------------------------------------------- stage

/// What the stages of one pipeline run share: the data, the model, the lazily built
/// regression and statistics, the current hyperparameters and estimate, and the
/// result being assembled. One workspace per output channel — or one for every output
/// (output() == Model::all_outputs) when the model shares_outputs(): θ then stacks
/// θ_1..θ_m and the covariance is the c × c one every θ_k has, or (API 11) the m blocks
/// [Cov(θ_1); …; Cov(θ_m)] stacked (m·c × c) when they differ (a Gaussian prior on a
/// shared mean: Posterior::covariance); or when it stacks_outputs() (API 9): one θ and its
/// covariance serve every output.
class Workspace {
 public:
  Workspace(const Dataset& data, Eigen::Index output, std::uint64_t seed);

  [[nodiscard]] const Dataset& data() const noexcept { return *data_; }
  [[nodiscard]] Eigen::Index output() const noexcept { return output_; }
  [[nodiscard]] std::uint64_t seed() const noexcept { return seed_; }
  /// The run's random engine, seeded from seed(); stages draw from it in order.
  [[nodiscard]] std::mt19937_64& rng() noexcept { return rng_; }

  void set_model(std::shared_ptr<const Model> model);
  [[nodiscard]] bool has_model() const noexcept { return static_cast<bool>(model_); }
  /// Throws std::logic_error when no model was set (the pipeline builder prevents it).
  [[nodiscard]] const Model& model() const;
  [[nodiscard]] std::shared_ptr<const Model> model_ptr() const { return model_; }

  /// Φ and Y, built on first use. For all_outputs: the stacked rows of a model that
  /// stacks_outputs (API 9); a DataError for one that shares them (the stages that need
  /// the rows, e.g. ls, work on one output; ml, fixed and eb work on the statistics).
  [[nodiscard]] const Regression& regression();
  /// R, r, yy, N, built on first use (timed as "statistics"); for all_outputs those of
  /// every output (a model that shares_outputs) or of the stacked rows (stacks_outputs). When the model's regressors depend on
  /// hyperparameters (Model::regressors_depend_on_hyperparameters): the statistics at
  /// `eta` (at the prior's initial η while eta is unset), rebuilt when eta changes.
  [[nodiscard]] const Stats& stats();
  /// The prior of the model for this data, built on first use.
  [[nodiscard]] const Prior& prior();

  /// Hyperparameters η (names in the prior's order) and σ², once a stage set them.
  std::optional<Eigen::VectorXd> eta;
  std::optional<double> sigma2;
  /// The current estimate of θ and (when known) its covariance.
  std::optional<Eigen::VectorXd> theta;
  std::optional<Eigen::MatrixXd> covariance;
  /// The true impulse response (length × nu) when the caller knows it (--truth).
  std::optional<Eigen::MatrixXd> truth;
  /// A time-varying truth (a truth file with columns g@K): each impulse response is valid
  /// from its 1-based sample `from` on, in increasing order; empty when not time-varying.
  /// In the user's units (a stage converts with `scaling`).
  using TimedTruth = bayesid::TimedTruth;  // bayesid/dataset.hpp
  std::vector<TimedTruth> truths;
  /// The truth in force at sample k (1-based): the last of `truths` with from ≤ k, else
  /// `truth`; nullptr when neither is known.
  [[nodiscard]] const Eigen::MatrixXd* truth_at(Eigen::Index k) const;
  /// The uncertainty of the current estimate, left by the stage that made it (pem, eb,
  /// fbs) for `confidence`; a stage that replaces the estimate resets or replaces it.
  std::shared_ptr<const ImpulseUncertainty> uncertainty;

  /// Result fields stages contribute ("g", "hyperparameters", ...).
  nlohmann::json result = nlohmann::json::object();
  /// Diagnostics: "warnings" (array of strings) and per-stage objects.
  nlohmann::json diagnostics = nlohmann::json::object();
  /// Seconds per phase ("statistics", "tuning", ...).
  nlohmann::json timing = nlohmann::json::object();

  /// The normalisation of data() (docs/algorithms.md, "Scale invariance"): data() is the
  /// record with input i divided by inputs(i) and the output by `output`, and θ in the
  /// user's units is theta ∘ θ. Empty vectors and 1: not normalised. A stage that takes
  /// values in the user's units (fixed: λ, σ²) converts them with user_to_internal; the
  /// pipeline converts θ, its covariance, η, σ² and the "evidence" field back.
  struct Scaling {
    Eigen::VectorXd inputs;
    double output = 1.0;
    Eigen::VectorXd theta;
  };
  Scaling scaling;
  /// Hyperparameter j (prior order) in the user's units ÷ the same in data()'s units: the
  /// square of its block's θ factor for a variance of θ (a `scale` hyperparameter on
  /// [0, ∞): λ, c), else 1.
  [[nodiscard]] double hyper_factor(Eigen::Index j);
  /// The square root of hyper_factor(j) (the θ factor of its block, or 1), which cannot
  /// overflow where the square could.
  [[nodiscard]] double hyper_theta_factor(Eigen::Index j);

  void warn(const std::string& message);
  /// Add `seconds` to timing[phase].
  void add_time(const std::string& phase, double seconds);

 private:
  const Dataset* data_;
  Eigen::Index output_;
  std::uint64_t seed_;
  std::mt19937_64 rng_;
  std::shared_ptr<const Model> model_;
  std::optional<Regression> regression_;
  std::optional<Stats> stats_;
  std::optional<Eigen::VectorXd> stats_eta_;  // the η stats_ was built at (regressors that depend on η)
  std::optional<Prior> prior_;
};

/// The state a streaming stage keeps across the chunks of one stream (current η, the
/// memory of its step rule, the statistics and a bounded buffer of recent samples):
/// docs/architecture.md, "Streaming". Made by Stage::stream for one workspace.
class StageStream {
 public:
  virtual ~StageStream();
  /// The next samples of the stream (in the units of the workspace; any number of rows).
  /// Returns one JSON object per update made (zero or more): what `updates` records.
  virtual std::vector<nlohmann::json> push(Workspace& workspace, const Dataset& rows) = 0;
  /// The end of the stream: a last update when samples of a partial chunk are pending,
  /// then the estimate (θ, covariance, η, σ²) and the stage's result fields go on the
  /// workspace, as Stage::run leaves them.
  virtual std::vector<nlohmann::json> finish(Workspace& workspace) = 0;
};

/// A pipeline step: reads and updates the workspace.
class Stage {
 public:
  virtual ~Stage();
  virtual void run(Workspace& workspace) const = 0;
  /// A streaming stage returns its state for a new stream over `workspace` (whose record
  /// holds no rows: they come through StageStream::push); run() over a whole record is
  /// then the same as one push and finish. Default: nullptr, the stage does not stream.
  [[nodiscard]] virtual std::unique_ptr<StageStream> stream(Workspace& workspace) const;
  /// The checks that need no data, run by Pipeline::build for `explain`, `fit` and every
  /// other command alike, before any data are read: `model` is the pipeline's model and
  /// `shape` a record with the run's input and output names and no rows (for the prior's
  /// hyperparameter names, which depend on the number of inputs). Throw SpecError
  /// (Config::fail_at) for a bad parameter. Default: nothing to check.
  virtual void check(const Model& model, const Dataset& shape) const;
};

// ---------------------------------------------------------------- dataset

/// One generated record, with its true impulse response when the generator knows it.
struct GeneratedData {
  Dataset data;
  Eigen::MatrixXd truth;  ///< length × nu true impulse response g(1..length); may be empty
  /// A time-varying truth (API 8): the impulse responses of the record's regimes, each
  /// valid from its 1-based sample `from` on, in increasing `from` starting at 1; empty
  /// for a time-invariant record. When given, `truth` is the one in force at the record's
  /// end (what a batch fit over the whole record is scored against). `bayesid simulate`
  /// writes them as columns g@K (one input), `bayesid study` and `fit` pass them on.
  std::vector<TimedTruth> truths;
};

/// A data source that is not a file: a simulator or a data bank.
class DatasetGenerator {
 public:
  virtual ~DatasetGenerator();
  [[nodiscard]] virtual std::size_t count() const = 0;
  /// Record `index` (0-based); reproducible from the generator's seed and the index alone.
  [[nodiscard]] virtual GeneratedData generate(std::size_t index) const = 0;
};

// ---------------------------------------------------------------- metric

/// What a metric scores: one run of a study (or of `bayesid fit`) — the pipeline's
/// result JSON and what the caller knows about the record.
struct MetricInput {
  const nlohmann::json& result;  ///< Pipeline::run's result
  const Dataset& data;           ///< the whole record (estimation and held-out rows)
  /// The true impulse response (length × nu); empty when the record has none.
  const Eigen::MatrixXd& truth;
  /// Rows [validate_from, N) of `data` were held out and scored (0: none); a separate
  /// validation record, when there was one, shows in result["validation"].
  Eigen::Index validate_from = 0;
};

/// A score of one run ("fit", "time", ...), looked up by name like every component.
class Metric {
 public:
  virtual ~Metric();
  /// Whether this run has what the metric needs (a truth, a validation part, ...).
  [[nodiscard]] virtual bool supports(const MetricInput& input) const = 0;
  /// The score, finite; throws DataError or NumericalError when it cannot be computed.
  [[nodiscard]] virtual double score(const MetricInput& input) const = 0;
};

// ---------------------------------------------------------------- kind traits

template <class T>
struct kind_of;
template <> struct kind_of<Kernel> { static constexpr Kind value = Kind::kernel; };
template <> struct kind_of<Model> { static constexpr Kind value = Kind::model; };
template <> struct kind_of<Optimizer> { static constexpr Kind value = Kind::optimizer; };
template <> struct kind_of<Sampler> { static constexpr Kind value = Kind::sampler; };
template <> struct kind_of<Stage> { static constexpr Kind value = Kind::stage; };
template <> struct kind_of<DatasetGenerator> { static constexpr Kind value = Kind::dataset; };
template <> struct kind_of<Metric> { static constexpr Kind value = Kind::metric; };

/// Wall-clock seconds since `start`.
[[nodiscard]] inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace bayesid
