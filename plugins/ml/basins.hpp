// Two ways a multistart saves the runs that would find an optimum again (ml(basins=true);
// Törn & Žilinskas, Global Optimization, Springer LNCS 350, 1989, ch. 4 on clustering methods):
//  - the hill test: a start from which f decreases at the quarter points of the segment to a
//    converged run's optimum lies in that optimum's basin of attraction; `ml` does not run it;
//  - joining a path: a run whose iterate comes within 1% (in every coordinate) of a point a
//    converged run evaluated continues that run's descent; `ml` stops it there.
// Header-only so that tests/stages can test both on analytic functions.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <bayesid/error.hpp>
#include <cmath>
#include <vector>

namespace bayesid::ml {

/// Whether f decreases strictly from f(from) = from_value through f at from + t(to − from),
/// t = 1/4, 1/2, 3/4, to f(to) = to_value. An evaluation that throws NumericalError or is not
/// finite answers no (a start whose segment crosses a region where f fails is run).
template <class F>
[[nodiscard]] bool descends_to(const F& f, const Eigen::VectorXd& from, double from_value, const Eigen::VectorXd& to,
                               double to_value) {
  double previous = from_value;
  for (const double t : {0.25, 0.5, 0.75}) {
    double v = 0.0;
    try {
      v = f(Eigen::VectorXd(from + t * (to - from)));
    } catch (const NumericalError&) {
      return false;
    }
    if (!(v < previous)) return false;  // NaN too
    previous = v;
  }
  return to_value < previous;
}

/// Whether a and b (points in an optimiser's coordinates) are the same place to 1%, coordinate
/// by coordinate: |a_j − b_j| ≤ fraction where the coordinate is a logarithm (in_log[j]: a
/// relative 1% of the hyperparameter), ≤ fraction·(hi − lo) on a finite box, ≤ fraction·max(|a_j|,
/// |b_j|) on a half line [lo ≥ 0, ∞) (a variance, searched in log by the optimisers), and
/// ≤ fraction·max(1, |a_j|, |b_j|) otherwise.
[[nodiscard]] inline bool near(const Eigen::VectorXd& a, const Eigen::VectorXd& b, const Eigen::VectorXd& lower,
                               const Eigen::VectorXd& upper, const std::vector<bool>& in_log, double fraction = 1e-2) {
  for (Eigen::Index j = 0; j < a.size(); ++j) {
    const double d = std::abs(a(j) - b(j));
    double allowed = 0.0;
    if (in_log[static_cast<std::size_t>(j)])
      allowed = fraction;
    else if (std::isfinite(lower(j)) && std::isfinite(upper(j)))
      allowed = fraction * (upper(j) - lower(j));
    else if (lower(j) >= 0.0)
      allowed = fraction * std::max(std::abs(a(j)), std::abs(b(j)));
    else
      allowed = fraction * std::max({1.0, std::abs(a(j)), std::abs(b(j))});
    if (!(d <= allowed)) return false;
  }
  return true;
}

}  // namespace bayesid::ml
