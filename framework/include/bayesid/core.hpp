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
#include <vector>

namespace bayesid {

class Kernel;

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

/// One hyperparameter of a kernel (or of a prior): its name, box and a starting value.
struct Hyper {
  std::string name;
  double lower = 0.0;
  double upper = 1.0;
  double initial = 0.5;
  /// A scale parameter (λ, c): optimisers and multi-start grids work on log(x).
  bool scale = false;
  std::string doc;
};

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
  /// ∂K/∂η_j for every j (dK.size() == hyper_count()).
  void gradient(const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const;

 private:
  std::vector<Block> blocks_;
  std::vector<Group> groups_;
  Eigen::Index dim_ = 0;
  Eigen::Index hyper_count_ = 0;
};

}  // namespace bayesid
