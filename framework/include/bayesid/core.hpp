// bayesid — the numerical core (DESIGN.md §2): one linear-Gaussian model
//
//     Y = Φ θ + E,   E ~ N(0, σ² W⁻¹),   θ ~ N(0, K(η))
//
// summarised by sufficient statistics. Everything N-sized happens when the
// statistics are built; everything after works on c×c matrices (c = dim θ).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace bayesid {

class Kernel;
struct TridiagonalInverse;

/// A materialised linear regression Y = Φ θ + E (rows a model uses).
struct Regression {
  Eigen::MatrixXd phi;  ///< N × c
  Eigen::VectorXd y;    ///< N
};

/// Sufficient statistics of Y = Φθ + E with weights W (diagonal):
/// R = ΦᵀWΦ, r = ΦᵀWY, yy = YᵀWY, the row count N and log det W.
struct Stats {
  Eigen::MatrixXd R;
  Eigen::VectorXd r;
  double yy = 0.0;
  double n = 0.0;        ///< number of rows (not weighted)
  double logdet_w = 0.0; ///< log det W (0 for unit weights)

  Stats() = default;
  explicit Stats(Eigen::Index dim);
  [[nodiscard]] Eigen::Index dim() const noexcept { return r.size(); }

  /// Add a block of m rows (m × c regressors, m outputs) with weight w: O(m c²).
  void add(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
           double weight = 1.0);
  /// Remove a block previously added with the same weight (sliding windows): O(m c²).
  void remove(const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& y,
              double weight = 1.0);
  /// Multiply every weight by gamma (forgetting factor): R, r, yy scale by gamma and
  /// log det W grows by N log gamma.
  void scale(double gamma);

  /// The plain product definition, for tests and for models without structure.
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
/// block gets a kernel; blocks in the same group share hyperparameters.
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

  std::vector<Block> blocks_;
  std::vector<Group> groups_;
  Eigen::Index dim_ = 0;
  Eigen::Index hyper_count_ = 0;
  Eigen::VectorXd lower_, upper_;  // the boxes of η, cached for contains()
};

/// −2 log p(Y | η, σ²) and its gradient (DESIGN.md §2, thesis eq. 2.46 / 4.12–4.13).
///
///   value = N log 2π + log det Σ_Y + YᵀΣ_Y⁻¹Y,   Σ_Y = ΦKΦᵀ + σ²W⁻¹,
///
/// i.e. the full constant N log 2π is included (and log det Σ_Y contains −log det W).
/// Computed from c×c factorisations only.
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
/// covariance σ²(R + σ²K⁻¹)⁻¹ = (R/σ² + K⁻¹)⁻¹.
struct Posterior {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;  ///< empty unless requested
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
  double derivative(const Stats& direction, const Eigen::VectorXd& eta, double sigma2);
  /// Use only the generic path (for tests of the fast path against it).
  void force_generic(bool on) noexcept { force_generic_ = on; }

  [[nodiscard]] const Stats& stats() const noexcept { return *stats_; }
  [[nodiscard]] const Prior& prior() const noexcept { return *prior_; }

 private:
  struct Buffers;
  bool fast(const Eigen::VectorXd& eta, double sigma2, bool gradient, Evidence& out);
  void generic(const Eigen::VectorXd& eta, double sigma2, bool gradient, Evidence& out);
  void check(const Eigen::VectorXd& eta, double sigma2) const;

  const Stats* stats_;
  const Prior* prior_;
  std::unique_ptr<Buffers> buffers_;
  bool force_generic_ = false;
};

/// The naive definition, eq. (2.46) with an N×N Σ_Y, for tests on small N only.
[[nodiscard]] double naive_evidence(const Regression& regression, const Eigen::MatrixXd& K, double sigma2);

/// Least squares from the statistics: θ = R⁺r by a complete orthogonal decomposition
/// of R (minimum norm when R is singular), σ² = ‖Y − Φθ‖²/(N − rank).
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
