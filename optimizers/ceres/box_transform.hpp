// The smooth, invertible map from R^d onto a box that lets the unconstrained Ceres
// L-BFGS minimiser honour hyperparameter bounds (DESIGN.md §6: "a documented smooth
// transform (Ceres)"). Coordinate by coordinate, x = T(z):
//
//   (−∞, ∞)    x = z                                   dx/dz = 1
//   [lo, ∞)    x = lo + exp(z)                         dx/dz = x − lo
//   (−∞, hi]   x = hi − exp(z)                         dx/dz = x − hi    (mirrored)
//   [lo, hi]   x = lo + (hi − lo)·s(z),  s = logistic  dx/dz = (hi − lo)·s(z)·s(−z)
//   lo = hi    x = lo (fixed)                          dx/dz = 0
//
// Why exp rather than softplus on a half line: the half-infinite hyperparameters are
// scales (λ, c, σ²) whose optimum can lie anywhere from 1e-6 to 1e6; exp makes the
// search uniform in log x (the thesis and Hyper::scale both treat them so), a step in z
// is a relative step in x, and the map is exactly invertible with z = log(x − lo).
// Softplus is linear for large z, so a λ of 1e4 would need steps of 1e4 in z.
// The logistic s(z) = 1/(1 + e^{−z}) = (1 + tanh(z/2))/2 is the log-odds map
// z = log((x − lo)/(hi − x)); it is evaluated from whichever end is nearer, so that
// points close to either bound keep full relative precision.
//
// The bounds are at z = ±∞, so a start on (or outside) a bound is first moved
// strictly inside (BoxTransform::interior): each finite bound b is kept at a distance
// of at least margin·max(1, |b|), and, on a finite box, at most margin·(hi − lo), the
// rule Ipopt applies with bound_push = bound_frac = margin.
//
// The chain rule gives ∇_z f(T(z)) = ∇_x f(x) ⊙ T'(z) (T is diagonal).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace bayesid::box_transform {

/// Which bounds of one coordinate are finite.
enum class Side { free, lower, upper, both, fixed };

/// The logistic s(z) = 1/(1 + e^{−z}) without overflow for any z.
inline double logistic(double z) noexcept {
  if (z >= 0) return 1.0 / (1.0 + std::exp(-z));
  const double e = std::exp(z);
  return e / (1.0 + e);
}

/// One coordinate's map x = T(z).
struct Coordinate {
  Side side = Side::free;
  double lo = -HUGE_VAL;
  double hi = HUGE_VAL;

  /// Throws std::invalid_argument for a NaN bound, lo > hi, lo = +∞ or hi = −∞.
  Coordinate(double lower, double upper) : lo(lower), hi(upper) {
    if (std::isnan(lo) || std::isnan(hi) || lo > hi || lo == HUGE_VAL || hi == -HUGE_VAL)
      throw std::invalid_argument("invalid bounds [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
    if (has_lo && has_hi)
      side = lo == hi ? Side::fixed : Side::both;
    else if (has_lo)
      side = Side::lower;
    else if (has_hi)
      side = Side::upper;
    else
      side = Side::free;
  }

  [[nodiscard]] double to_x(double z) const noexcept {
    switch (side) {
      case Side::free: return z;
      case Side::lower: return lo + std::exp(z);
      case Side::upper: return hi - std::exp(z);
      case Side::both: {
        const double w = hi - lo;
        // From the nearer end: lo + w·s(z) for z ≤ 0, hi − w·s(−z) for z > 0.
        const double x = z <= 0 ? lo + w * logistic(z) : hi - w * logistic(-z);
        return std::clamp(x, lo, hi);
      }
      case Side::fixed: return lo;
    }
    return z;
  }

  /// dx/dz at z.
  [[nodiscard]] double derivative(double z) const noexcept {
    switch (side) {
      case Side::free: return 1.0;
      case Side::lower: return std::exp(z);
      case Side::upper: return -std::exp(z);
      case Side::both: return (hi - lo) * logistic(z) * logistic(-z);
      case Side::fixed: return 0.0;
    }
    return 1.0;
  }

  /// z = T⁻¹(x) for x strictly inside the box (±∞ on a bound).
  [[nodiscard]] double to_z(double x) const noexcept {
    switch (side) {
      case Side::free: return x;
      case Side::lower: return std::log(x - lo);
      case Side::upper: return std::log(hi - x);
      case Side::both: return std::log(x - lo) - std::log(hi - x);
      case Side::fixed: return 0.0;
    }
    return x;
  }

  /// x moved strictly inside the box by the margin rule above (x must be finite).
  [[nodiscard]] double interior(double x, double margin) const noexcept {
    const auto push = [&](double b) { return margin * std::max(1.0, std::abs(b)); };
    switch (side) {
      case Side::free: return x;
      case Side::lower: return std::max(x, lo + push(lo));
      case Side::upper: return std::min(x, hi - push(hi));
      case Side::both: {
        const double w = hi - lo;
        const double dl = std::min(push(lo), margin * w), du = std::min(push(hi), margin * w);
        return std::clamp(x, lo + dl, hi - du);
      }
      case Side::fixed: return lo;
    }
    return x;
  }
};

/// The product map over a whole box.
class BoxTransform {
 public:
  BoxTransform(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
    if (lower.size() != upper.size()) throw std::invalid_argument("lower and upper bounds differ in length");
    coordinates_.reserve(static_cast<std::size_t>(lower.size()));
    for (Eigen::Index i = 0; i < lower.size(); ++i) coordinates_.emplace_back(lower(i), upper(i));
  }

  [[nodiscard]] Eigen::Index dim() const noexcept { return static_cast<Eigen::Index>(coordinates_.size()); }
  [[nodiscard]] const Coordinate& operator[](Eigen::Index i) const { return coordinates_[static_cast<std::size_t>(i)]; }

  [[nodiscard]] Eigen::VectorXd to_x(const Eigen::Ref<const Eigen::VectorXd>& z) const {
    Eigen::VectorXd x(dim());
    for (Eigen::Index i = 0; i < dim(); ++i) x(i) = (*this)[i].to_x(z(i));
    return x;
  }
  /// The diagonal of the Jacobian dx/dz.
  [[nodiscard]] Eigen::VectorXd derivative(const Eigen::Ref<const Eigen::VectorXd>& z) const {
    Eigen::VectorXd d(dim());
    for (Eigen::Index i = 0; i < dim(); ++i) d(i) = (*this)[i].derivative(z(i));
    return d;
  }
  [[nodiscard]] Eigen::VectorXd to_z(const Eigen::Ref<const Eigen::VectorXd>& x) const {
    Eigen::VectorXd z(dim());
    for (Eigen::Index i = 0; i < dim(); ++i) z(i) = (*this)[i].to_z(x(i));
    return z;
  }
  [[nodiscard]] Eigen::VectorXd interior(const Eigen::Ref<const Eigen::VectorXd>& x, double margin) const {
    Eigen::VectorXd y(dim());
    for (Eigen::Index i = 0; i < dim(); ++i) y(i) = (*this)[i].interior(x(i), margin);
    return y;
  }

 private:
  std::vector<Coordinate> coordinates_;
};

}  // namespace bayesid::box_transform
