// bayesid — the numerical core (DESIGN.md §2): one linear-Gaussian model
//
//     y_k = Ψ_k β(η) + Φ θ_k + e_k,   e_k ~ N(0, σ² W⁻¹),   θ_k ~ N(0, K(η)),   k = 1..m
//
// summarised by sufficient statistics: m ≥ 1 outputs that share Φ, W and the prior
// (thesis eq. 6.25–6.29, φ(x)ᵀ ⊗ I), and an optional mean Ψ_k β(η) of the data (eq. 6.21,
// 6.30–6.31). Everything N-sized happens when the statistics are built; everything
// after works on c×c matrices (c = dim θ_k), one factorisation for all m outputs.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace bayesid {

class Kernel;
struct TridiagonalInverse;

/// A materialised linear regression Y = Ψβ + Φ θ + E (rows a model uses).
struct Regression {
  Eigen::MatrixXd phi;  ///< N × c
  Eigen::VectorXd y;    ///< N
  /// N × p mean regressors Ψ (thesis eq. 6.21/6.31: the mean ψ(x)ᵀπ of an RBD model),
  /// whose coefficients β(η) the prior gives (Prior::set_mean). Empty: no mean.
  Eigen::MatrixXd psi = {};
};

/// Sufficient statistics of Y = Φθ + E with weights W (diagonal):
/// R = ΦᵀWΦ, r = ΦᵀWY, yy = YᵀWY, the row count N and log det W.
///
/// Plugin API 5: several outputs y_1..y_m that share Φ and W (r, yy are output 1's; the
/// others in r_more, yy_more) and mean regressors Ψ_k (thesis eq. 6.21: y_k = Ψ_kβ + Φθ_k
/// + e_k) through their cross products. A single-output Stats without a mean leaves the
/// new members empty and is what it was in API 4.
struct Stats {
  Eigen::MatrixXd R;
  Eigen::VectorXd r;
  double yy = 0.0;
  double n = 0.0;        ///< number of rows (not weighted), per output
  double logdet_w = 0.0; ///< log det W (0 for unit weights), per output
  /// Outputs 2..m sharing Φ and W: column k−2 is ΦᵀWy_k (c × (m−1); empty: one output).
  Eigen::MatrixXd r_more;
  Eigen::VectorXd yy_more;  ///< m−1: y_kᵀWy_k, k = 2..m
  /// Mean regressors (p columns, Ψ_k for output k; empty: no mean): block k (0-based) of
  /// columns k·p..k·p+p−1 of mean_cross is ΦᵀWΨ_k (c × p·m), of mean_gram Ψ_kᵀWΨ_k
  /// (p × p·m); column k of mean_rhs is Ψ_kᵀWy_k (p × m).
  Eigen::MatrixXd mean_cross, mean_gram, mean_rhs;

  Stats() = default;
  explicit Stats(Eigen::Index dim);
  [[nodiscard]] Eigen::Index dim() const noexcept { return r.size(); }
  /// m, the number of outputs sharing Φ.
  [[nodiscard]] Eigen::Index outputs() const noexcept { return 1 + r_more.cols(); }
  /// p, the number of mean regressors (0: no mean).
  [[nodiscard]] Eigen::Index mean_dim() const noexcept { return mean_rhs.rows(); }
  /// ΦᵀWy_k and y_kᵀWy_k of output k (0-based).
  [[nodiscard]] Eigen::Ref<const Eigen::VectorXd> r_of(Eigen::Index k) const;
  [[nodiscard]] double yy_of(Eigen::Index k) const;
  /// The single-output statistics of output k (with its mean block): for tests and for
  /// per-output references.
  [[nodiscard]] Stats output(Eigen::Index k) const;
  /// Statistics of m outputs sharing Φ (N × c) from the rows: Y is N × m, psi either
  /// empty or one N × p matrix per output (unit weights).
  [[nodiscard]] static Stats shared(const Eigen::MatrixXd& phi, const Eigen::MatrixXd& Y,
                                    const std::vector<Eigen::MatrixXd>& psi = {});

  /// Add a block of m rows (m × c regressors, m outputs) with weight w: O(m c²).
  void add(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
           double weight = 1.0);
  /// Remove a block previously added with the same weight (sliding windows): O(m c²).
  void remove(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
              double weight = 1.0);
  /// (add and remove take one output without a mean; they throw std::logic_error on
  /// statistics with several outputs or a mean.)
  /// Multiply every weight by gamma (forgetting factor): R, r, yy (and the other outputs'
  /// and the mean's products) scale by gamma and log det W grows by N log gamma.
  void scale(double gamma);

  /// The plain product definition, for tests and for models without structure (with the
  /// mean regressors when regression.psi has columns).
  [[nodiscard]] static Stats from_regression(const Regression& regression);
};

/// A signal entering a regressor through lags 1..lags: columns s(t − k).
struct LaggedSignal {
  Eigen::VectorXd values;  ///< s(0..N−1)
  Eigen::Index lags = 0;
};

/// Regressors made of lagged signals (FIR: the inputs; ARX: the output and the
/// inputs): row t = first..N−1 of Φ is [s_1(t−1..t−n_1), s_2(t−1..t−n_2), ...],
/// with s(τ) = 0 for τ < 0 (zero initial conditions), and Y = y(first..N−1).
[[nodiscard]] Regression lagged_regression(const std::vector<LaggedSignal>& signals, const Eigen::VectorXd& y,
                                           Eigen::Index first);
/// The statistics of the same regression from the shift structure of Φ:
/// R(i+1, j+1) = R(i, j) + boundary terms, so O(N·c + c²) instead of O(N·c²).
[[nodiscard]] Stats lagged_statistics(const std::vector<LaggedSignal>& signals, const Eigen::VectorXd& y,
                                      Eigen::Index first);
/// Streaming (docs/architecture.md, "Streaming"): add rows t = first..end−1 of the same
/// regression to `stats`, row t with weight `weight`·γ^{end−1−t} (the newest row gets
/// `weight`; γ = 1: equal weights; weight < 0 removes rows added with |weight|, a
/// window's downdate). The signals and y may be a buffer of the recent past: s(τ) = 0 for
/// τ < 0 is exact only when the buffer starts at the record's start or first ≥ the
/// largest lag. Shift structure, run from the last row and column towards the first
/// (so each step multiplies by γ ≤ 1 and rounding errors shrink):
///   ΔR(k, l) = γ ΔR(k+1, l+1) + w x_a(end−1, k) x_b(end−1, l) − w γ^m x_a(first−1, k) x_b(first−1, l),
/// m = end − first: O(m·c + c²). n grows by ±m, log det W by m log w + log γ · m(m−1)/2.
void lagged_statistics_append(const std::vector<LaggedSignal>& signals, const Eigen::VectorXd& y, Eigen::Index first,
                              Eigen::Index end, Stats& stats, double gamma = 1.0, double weight = 1.0);

/// One hyperparameter of a kernel (or of a prior): its name, box and a starting value.
///
/// Name rule (checked with a PluginError, exit 4, when a kernel's hyperparameters are
/// first read — see check_hyperparameter_names() below): [a-z][a-z0-9_]*, unique
/// within the kernel, never containing '.' (the framework prefixes names: "k1." in a
/// sum, "y." / "u." in ARX).
///
/// Two independent flags say how `ml` searches the value (docs/writing-a-plugin.md §2):
///  - `log`: the value is searched in log coordinates. `ml` optimises log x when the
///    lower bound is positive and finite (a length-scale ℓ ∈ [1e-3, 1000]), and a grid
///    it makes itself is spaced geometrically. (With lower bound 0 — a variance λ — the
///    optimisers' own box transforms already work in log x: Ceres' x = exp(z).)
///  - `magnitude`: the value is a variance of θ (λ of TC, c of DC). Its multi-start grid
///    is multiples of the data-driven scale s = max θ²_LS of its blocks ({0.01, 0.1, 1, 10}
///    or `grid` read as multipliers), so the search moves with θ² when the data are
///    rescaled; "0 at the optimum" is judged relative to the data too.
/// `grid` is absolute (values of x) unless `magnitude` is set.
struct Hyper {
  std::string name;
  double lower = 0.0;
  double upper = 1.0;
  double initial = 0.5;
  /// Search in log coordinates (see above).
  bool log = false;
  /// A variance of θ: grid as multiples of max θ²_LS (see above).
  bool magnitude = false;
  std::string doc;
  /// Optional starting values for the multi-start grid of `ml`: absolute values, or
  /// multipliers of max θ²_LS when `magnitude`. Empty: the stage chooses.
  std::vector<double> grid = {};
};

/// Whether `name` is a valid hyperparameter name: [a-z][a-z0-9_]* — or, with
/// `prefixed`, such segments joined by '.' (the names a composite kernel or a prior
/// builds: "k1.lambda", "y.beta").
[[nodiscard]] bool valid_hyper_name(std::string_view name, bool prefixed = false) noexcept;
/// Throws PluginError (exit 4) when a name breaks the rule above or two names are equal.
/// `who` names the component in the message ("kernel 'my_kernel'").
void check_hyperparameter_names(const std::vector<Hyper>& hypers, std::string_view who, bool prefixed = false);

/// Block-diagonal prior covariance built from kernels: θ is cut into blocks, each
/// block gets a kernel; blocks in the same group share hyperparameters. Blocks may mix
/// a parametric part with an input-space part (thesis eq. 6.39: [ψᵀ, φᵀ ⊗ I] with γ²I and
/// ρ²I). Plugin API 5 adds hyperparameters outside K (`add_hyperparameters`: the RBD
/// mean's π, the random features' width τ, which enter the regressors or the mean and
/// have ∂K/∂η = 0) and the mean β(η) of the mean regressors (`set_mean`, eq. 6.30–6.31).
class Prior {
 public:
  struct Block {
    std::shared_ptr<const Kernel> kernel;
    Eigen::Index offset = 0;
    Eigen::Index size = 0;
    int group = 0;  ///< index into groups()
  };
  struct Group {
    std::shared_ptr<const Kernel> kernel;
    std::string prefix;     ///< "" or "y." / "u." — prepended to hyperparameter names
    Eigen::Index first = 0; ///< index of the group's first hyperparameter in η
    Eigen::Index count = 0;
  };

  /// Add a block of `size` parameters with its own hyperparameters (named prefix+name).
  void add_block(std::shared_ptr<const Kernel> kernel, Eigen::Index size, std::string prefix = {});
  /// Add a block that shares the hyperparameters of the group of block `block_index`.
  void add_shared_block(std::size_t block_index, Eigen::Index size);
  /// Append hyperparameters that K does not depend on (named prefix+name; the names
  /// follow the kernels' rule): they come after every kernel's in η, in the order
  /// added. Returns the index of the first. They enter the mean (set_mean) or the
  /// regressors (Model::statistics with η, MarginalLikelihood::derivative).
  Eigen::Index add_hyperparameters(const std::vector<Hyper>& hypers, const std::string& prefix = {});
  /// The mean coefficients β(η) ∈ R^p of the mean regressors Ψ (Stats::mean_*), and
  /// when `jacobian` is non-null ∂β/∂η (p × hyper_count()). Must not allocate once β and
  /// the Jacobian have their sizes (it is called in the evidence's inner loop).
  using MeanFunction = std::function<void(const Eigen::VectorXd& eta, Eigen::VectorXd& beta, Eigen::MatrixXd* jacobian)>;
  void set_mean(Eigen::Index p, MeanFunction mean);
  /// β = η[first..first+p) (the RBD mean's π as a hyperparameter, SP of eq. 6.30).
  void set_mean_from_hyperparameters(Eigen::Index first, Eigen::Index p);
  /// A fixed β (SP2 of eq. 6.34–6.35: π̂ from least squares first).
  void set_fixed_mean(Eigen::VectorXd beta);
  /// A Gaussian prior β ~ N(0, K_β(ξ)) on the mean's coefficients (plugin API 10; SPK of eq.
  /// 6.38–6.42 with one π for every output: K_β = γ²I). `kernel`'s hyperparameters ξ join η
  /// as a group without a block of θ (named prefix+name; add it, like a block, before
  /// add_hyperparameters). MarginalLikelihood then adds to the value of the mean β(η)
  ///   E(η) = βᵀK_β⁻¹β + log det K_β + log det(K_β⁻¹ + G),   G = Σ_k Ψ_kᵀΣ_Y⁻¹Ψ_k,
  /// whose minimum over β (the mean from hyperparameters) is the marginal likelihood with β
  /// integrated out, −2 log ∫ p(Y | β, η) N(β; 0, K_β) dβ, reached at β = E[β | Y, η];
  /// elsewhere it is an upper bound (docs/algorithms.md, "A Gaussian mean").
  void add_mean_prior(std::shared_ptr<const Kernel> kernel, std::string prefix = {});
  /// Whether add_mean_prior was called.
  [[nodiscard]] bool has_mean_prior() const noexcept { return mean_prior_group_ >= 0; }
  /// K_β(ξ) (p × p, p = mean_dim()) at η; throws std::logic_error without a mean prior.
  void mean_prior_matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const;
  /// ∂K_β/∂η_j for every j of η (hyper_count() entries; zero outside the group's ξ).
  void mean_prior_gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const;
  /// The group of the mean prior's hyperparameters (its first, count); throws without one.
  [[nodiscard]] const Group& mean_prior_group() const;
  /// p (0: the data have zero mean).
  [[nodiscard]] Eigen::Index mean_dim() const noexcept { return mean_dim_; }
  /// The index in η of β's first coefficient when the mean comes from hyperparameters
  /// (set_mean_from_hyperparameters), else −1.
  [[nodiscard]] Eigen::Index mean_offset() const noexcept { return mean_offset_; }
  /// β(η) and its Jacobian (see set_mean); throws std::logic_error without a mean.
  void mean(const Eigen::VectorXd& eta, Eigen::VectorXd& beta, Eigen::MatrixXd* jacobian) const;

  [[nodiscard]] Eigen::Index dim() const noexcept { return dim_; }
  [[nodiscard]] Eigen::Index hyper_count() const noexcept { return hyper_count_; }
  [[nodiscard]] const std::vector<Block>& blocks() const noexcept { return blocks_; }
  [[nodiscard]] const std::vector<Group>& groups() const noexcept { return groups_; }
  /// All hyperparameters in η order, names prefixed.
  [[nodiscard]] std::vector<Hyper> hyperparameters() const;
  [[nodiscard]] Eigen::VectorXd initial() const;

  /// K(η): c × c, block diagonal.
  void matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const;
  /// K(η)⁻¹ as a tridiagonal matrix (with derivatives) when every block's kernel has
  /// one at this η; blocks are uncoupled (zeros between them). False otherwise.
  bool tridiagonal_inverse(const Eigen::VectorXd& eta, TridiagonalInverse& out) const;
  /// Whether every hyperparameter lies in its box.
  [[nodiscard]] bool contains(const Eigen::VectorXd& eta) const;
  /// ∂K/∂η_j for every j (dK.size() == hyper_count()).
  void gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const;

 private:
  friend class MarginalLikelihood;
  /// Per-caller workspace of the three functions above (framework/src/prior_scratch.hpp):
  /// with it they allocate nothing once the sizes are set.
  struct Scratch;
  void matrix(const Eigen::VectorXd& eta, Eigen::MatrixXd& K, Scratch& scratch) const;
  bool tridiagonal_inverse(const Eigen::VectorXd& eta, TridiagonalInverse& out, Scratch& scratch) const;
  void gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK, Scratch& scratch) const;

  void add_group(const std::shared_ptr<const Kernel>& kernel, std::string prefix);

  std::vector<Block> blocks_;
  std::vector<Group> groups_;
  std::vector<Hyper> extra_;  // add_hyperparameters, names prefixed
  MeanFunction mean_;
  Eigen::Index mean_dim_ = 0;
  int mean_prior_group_ = -1;       // index into groups_ of add_mean_prior's kernel (-1: none)
  Eigen::Index mean_offset_ = -1;  // η index of β's first coefficient (set_mean_from_hyperparameters; -1: none)
  Eigen::Index dim_ = 0;
  Eigen::Index hyper_count_ = 0;
  Eigen::VectorXd lower_, upper_;  // the boxes of η, cached for contains()
};

/// −2 log p(Y | η, σ²) and its gradient (DESIGN.md §2, thesis eq. 2.46 / 4.12–4.13).
///
///   value = Σ_k [N log 2π + log det Σ_Y + ỹ_kᵀΣ_Y⁻¹ỹ_k],   Σ_Y = ΦKΦᵀ + σ²W⁻¹,   ỹ_k = y_k − Ψ_kβ(η),
///
/// summed over the m outputs of the statistics (one output: the API 4 value), i.e. the
/// full constant N log 2π is included (and log det Σ_Y contains −log det W).
/// Computed from c×c factorisations only: one for all m outputs.
struct Evidence {
  double value = 0.0;
  Eigen::VectorXd d_eta;  ///< ∂value/∂η (when requested)
  /// The log-determinant part of d_eta: ∂ log det Σ_Y / ∂η (when requested); the rest,
  /// d_eta − d_logdet, is ∂(YᵀΣ_Y⁻¹Y)/∂η. For a scale λ (K = λK_β) d_logdet ≥ 0 and the
  /// rest ≤ 0: the split V − U of SGP's scaling (thesis eq. 4.20–4.22).
  Eigen::VectorXd d_logdet;
  double d_sigma2 = 0.0;  ///< ∂value/∂σ² (when requested)
  bool fast_path = false; ///< K⁻¹ tridiagonal in closed form was used
  bool clamped = false;   ///< K was numerically singular: tiny or negative pivots set to 0
};

/// The posterior of θ (thesis eq. 2.52–2.53, 2.59): mean (R + σ²K⁻¹)⁻¹ r and
/// covariance σ²(R + σ²K⁻¹)⁻¹ = (R/σ² + K⁻¹)⁻¹. With m outputs (and a mean: r_k − ΦᵀWΨ_kβ
/// for r) the mean stacks θ̂_1..θ̂_m (c·m) and the covariance, the same for every output
/// (they are independent a posteriori), is c × c.
struct Posterior {
  Eigen::VectorXd mean;  ///< θ̂_1..θ̂_m stacked (c·m)
  /// Empty unless requested; else the c × c covariance every θ_k has, σ²(R + σ²K⁻¹)⁻¹. With a
  /// Gaussian prior on the mean's coefficients (Prior::add_mean_prior, API 11) β is integrated
  /// out and each output has its own, σ²Ξ + Z_kH⁻¹Z_kᵀ: c × c for one output, the m blocks
  /// [Cov(θ_1 | Y); …; Cov(θ_m | Y)] stacked (m·c × c) for m > 1.
  Eigen::MatrixXd covariance;
};

/// The rows behind a model's statistics at η and how they move with η (plugin API 13): Φ (N × c),
/// the outputs Y (N × m), the mean regressors Ψ_k (one N × p matrix per output, or none) and,
/// for each hyperparameter η_j, ∂Φ/∂η_j (N × c; 0 × 0 where Φ does not move with η_j). The rows
/// are unweighted (W = I), Ψ and Y do not move, and the statistics they go with are
/// Stats::shared(phi, y, psi). MarginalLikelihood::evaluate with them gives the gradient through
/// Φ from one N × c × c product for every such η_j together, where ∂Stats/∂η_j costs one each.
struct RowDirections {
  Eigen::MatrixXd phi, y;
  std::vector<Eigen::MatrixXd> psi, dphi;
};

/// Evaluates the marginal likelihood of one Stats/Prior pair many times (an
/// optimiser's inner loop) with c×c buffers preallocated at construction: after the
/// first call, `evaluate(eta, sigma2, gradient, out)` allocates nothing (when the
/// kernels' own functions do not; the bundled tc, dc, ss and diag do not) — a fresh
/// process pays a page fault per allocation. Not thread-safe.
///
/// Fast path (every kernel has a closed-form tridiagonal K⁻¹ = T and K is not
/// singular): one Cholesky M = σ²T + R = LLᵀ,
///   value = N log 2π − log det W + (N−c) log σ² + log det K + log det M + (yy − rᵀM⁻¹r)/σ²,
///   ∂/∂η_j = ∂ log det K + σ² tr(M⁻¹ ∂T) + αᵀ ∂T α,   α = M⁻¹r,
///   ∂/∂σ² = (N−c)/σ² + tr(M⁻¹T) + αᵀTα/σ² − (yy − rᵀα)/σ⁴,
/// where only the tridiagonal band of M⁻¹ is needed (from L⁻¹).
/// Generic path (any kernel, singular K included): K = L̃L̃ᵀ from a pivoted LDLᵀ
/// (negative/tiny pivots clamped to 0), S = σ²I + L̃ᵀRL̃ = CCᵀ (thesis eq. 4.13):
///   value = N log 2π − log det W + (N−c) log σ² + log det S + (yy − ‖C⁻¹L̃ᵀr‖²)/σ²,
/// gradient from Q = ΦᵀΣ⁻¹Φ and b = ΦᵀΣ⁻¹Y expressed in c-space (docs/algorithms.md).
///
/// Several outputs (Stats::outputs() = m): the log-determinant terms count m times and
/// the quadratic terms sum over the outputs, from the same factor (thesis eq. 6.25–6.29).
/// A mean (Stats::mean_dim() = Prior::mean_dim() = p): r_k and yy_k become those of
/// ỹ_k = y_k − Ψ_kβ, and ∂value/∂η gains Jᵀ ∂value/∂β with J = ∂β/∂η and
///   ∂value/∂β = −(2/σ²) Σ_k Ψ_kᵀW(ỹ_k − Φθ̂_k),   θ̂_k the posterior mean
/// (docs/algorithms.md, "Several outputs and a mean").
class MarginalLikelihood {
 public:
  MarginalLikelihood(const Stats& stats, const Prior& prior);
  ~MarginalLikelihood();
  MarginalLikelihood(const MarginalLikelihood&) = delete;
  MarginalLikelihood& operator=(const MarginalLikelihood&) = delete;

  /// Throws NumericalError for σ² ≤ 0, non-finite or out-of-box η, or a failed factorisation.
  Evidence evaluate(const Eigen::VectorXd& eta, double sigma2, bool gradient = true);
  /// The same into `out` (its d_eta keeps its storage): the allocation-free form for
  /// inner loops. `eta` may be a segment (it is copied into a preallocated buffer).
  void evaluate(const Eigen::Ref<const Eigen::VectorXd>& eta, double sigma2, bool gradient, Evidence& out);
  Posterior posterior(const Eigen::VectorXd& eta, double sigma2, bool covariance = true);
  /// The derivative of the value when the statistics move along `direction` (its R, r,
  /// yy and logdet_w are dR/ds, dr/ds, dyy/ds and d log det W/ds; its n is ignored): with
  /// S = σ²I + L̃ᵀRL̃ and u = S⁻¹L̃ᵀr (generic path, any kernel),
  ///   d value/ds = −d log det W + tr(S⁻¹L̃ᵀ dR L̃) + (dyy − 2uᵀL̃ᵀdr + uᵀL̃ᵀdR L̃u)/σ².
  /// With the statistics weighted by Γ = diag(γ^{k−t}) and direction = ∂/∂γ of them this
  /// is ∂f/∂γ of the estimated forgetting factor's evidence (thesis eq. 4.50–4.53). O(c³).
  /// Regressors that depend on a hyperparameter (the random features' width τ, Φ(τ)):
  /// with direction = ∂Stats/∂τ (Model::statistics with derivatives) this is the part of
  /// ∂value/∂τ that flows through the regressors; the rest (through K, the mean) is in
  /// evaluate()'s d_eta. With m outputs and a mean the direction carries the same
  /// members (d r_more, d mean_cross, ...; empty ones count as 0) and the terms sum over
  /// the outputs (m·tr(S⁻¹L̃ᵀdRL̃) for the log determinant).
  double derivative(const Stats& direction, const Eigen::VectorXd& eta, double sigma2);
  /// evaluate() for regressors that depend on hyperparameters: `directions[j]` is
  /// ∂Stats/∂η_j (an empty Stats, dim 0: Φ does not depend on η_j), and d_eta(j) gains
  /// derivative(directions[j]). The statistics this object reads must already be those
  /// at η (the caller refreshes them in place before the call).
  void evaluate(const Eigen::Ref<const Eigen::VectorXd>& eta, double sigma2, const std::vector<Stats>& directions,
                Evidence& out);
  /// evaluate() with the rows (plugin API 13): the same value and gradient as with directions
  /// ∂Stats/∂η_j of rows.phi moving along rows.dphi[j], from
  ///   ∂value/∂η_j += 2⟨m·ΦΞ − E Θᵀ/σ², ∂Φ/∂η_j⟩,   Ξ = (R + σ²K⁻¹)⁻¹, Θ = [θ̂_k], E = Ỹ − ΦΘ,
  /// Ỹ_k = y_k − Ψ_kβ, and with a prior on the mean (Prior::add_mean_prior) its part
  /// (ΦQ − Σ_kΨ_kW_kᵀ)/σ² beside m·ΦΞ (docs/algorithms.md, "Directions from the rows"):
  /// O(Nc² + c³) once and O(Nc) per moving hyperparameter. The statistics this object reads
  /// must be those of the rows.
  void evaluate(const Eigen::Ref<const Eigen::VectorXd>& eta, double sigma2, const RowDirections& rows, Evidence& out);
  /// After an evaluate() that took the fast path (Evidence::fast_path): α = M⁻¹(r − ΦᵀWΨβ),
  /// one column per output, the posterior mean of θ at that (η, σ²) (eq. 2.59), which a
  /// caller may keep instead of a posterior() factorisation (the online stage's step does).
  /// nullptr when the last evaluate() took the generic path or threw.
  [[nodiscard]] const Eigen::MatrixXd* fast_path_mean() const noexcept;
  /// The mean's coefficients that minimise the value over β with η's other entries and σ²
  /// fixed (plugin API 13): with G = Σ_k Ψ_kᵀΣ_Y⁻¹Ψ_k and g = Σ_k Ψ_kᵀΣ_Y⁻¹y_k, the generalised
  /// least-squares estimate β̂ = G⁻¹g (thesis eq. 6.45), or with a prior β ~ N(0, K_β)
  /// (Prior::add_mean_prior) the posterior mean (K_β⁻¹ + G)⁻¹g. The value is quadratic in β, so
  /// for a mean from hyperparameters (Prior::mean_offset() ≥ 0) the value at η with that block
  /// replaced by β̂ is the profile likelihood (6.46), and there the gradient's other entries are
  /// the profile's (∂value/∂β = 0: the envelope theorem). From Ξ = (R + σ²K⁻¹)⁻¹ applied to the
  /// mean's cross products (Ψ_kᵀΣ_Y⁻¹Ψ_k = (Ψ_kᵀWΨ_k − C_kᵀΞC_k)/σ², C_k = ΦᵀWΨ_k): O(c³/3 +
  /// c²pm). NumericalError when G (or K_β⁻¹ + G) is not positive definite — the mean's
  /// regressors are not identifiable from these data. std::logic_error without a mean.
  void profile_mean(const Eigen::Ref<const Eigen::VectorXd>& eta, double sigma2, Eigen::VectorXd& beta);
  /// Use only the generic path (for tests of the fast path against it).
  void force_generic(bool on) noexcept { force_generic_ = on; }

  [[nodiscard]] const Stats& stats() const noexcept { return *stats_; }
  [[nodiscard]] const Prior& prior() const noexcept { return *prior_; }

 private:
  struct Buffers;
  bool fast(const Eigen::VectorXd& eta, double sigma2, bool gradient, Evidence& out);
  void generic(const Eigen::VectorXd& eta, double sigma2, bool gradient, Evidence& out);
  void check(const Eigen::VectorXd& eta, double sigma2) const;
  void prepare(const Eigen::VectorXd& eta, bool gradient);
  void mean_gradient(const Eigen::MatrixXd& theta, double sigma2, Evidence& out);
  double direction_term(const Stats& direction, double sigma2);
  void mean_prior(const Eigen::VectorXd& eta, double sigma2, bool gradient, bool fast_path, Evidence& out);
  void mean_prior_covariance(const Eigen::VectorXd& eta, double sigma2, bool fast_path, Eigen::MatrixXd& cov);
  [[nodiscard]] double mean_prior_direction(const Stats& direction, double sigma2) const;

  const Stats* stats_;
  const Prior* prior_;
  std::unique_ptr<Buffers> buffers_;
  bool force_generic_ = false;
  bool last_fast_ = false;  // the last evaluate() took the fast path: buffers_->alpha is its α
};

/// The naive definition, eq. (2.46) with an N×N Σ_Y, for tests on small N only (with
/// the mean Ψβ when regression.psi has columns and beta is given).
[[nodiscard]] double naive_evidence(const Regression& regression, const Eigen::MatrixXd& K, double sigma2,
                                    const Eigen::VectorXd& beta = {});

/// Least squares from the statistics: θ = R⁺r by a complete orthogonal decomposition
/// of R (minimum norm when R is singular), σ² = ‖Y − Φθ‖²/(N − rank). Several outputs:
/// θ stacks θ_1..θ_m and σ² pools the residuals, Σ_k‖y_k − Φθ_k‖² / (m(N − rank)). A
/// mean in the statistics is ignored (least squares of y on Φ alone).
struct LeastSquares {
  Eigen::VectorXd theta;
  double sigma2 = 0.0;
  Eigen::Index rank = 0;
};
/// Throws NumericalError when N ≤ rank or the residual is zero.
[[nodiscard]] LeastSquares least_squares(const Stats& stats);

/// The low-bias least-squares noise variance: ‖Y − Φθ_LS‖² / (N − rank R), from the
/// statistics via a rank-revealing factorisation of R. Throws NumericalError when
/// N ≤ rank (no residual degrees of freedom). `rank` receives the numerical rank.
[[nodiscard]] double ls_noise_variance(const Stats& stats, Eigen::Index* rank = nullptr);

}  // namespace bayesid
