// How a multistart saves the runs that would only find an optimum again (ml(basins=true)):
// a run whose next point comes within 1% (in every coordinate) of an iterate of an earlier
// converged run continues that descent, and `ml` stops it there (trajectory merging, in the
// spirit of the clustering methods of Törn & Žilinskas, Global Optimization, Springer LNCS 350,
// 1989, ch. 4). The hill test of those methods — a start from which f decreases along the
// segment to an earlier optimum is in its basin — was tried and dropped: on the Panda's SPK and
// the UR10's FVA evidence such a start's own run reaches a better optimum (docs/algorithms.md).
// Header-only so that tests/stages can test it.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <vector>

namespace bayesid::ml {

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
