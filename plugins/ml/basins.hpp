// The hill test of clustering multistart methods (Törn & Žilinskas, Global Optimization,
// Springer LNCS 350, 1989): a start from which f decreases at the quarter points of the
// segment to a point a converged run started from or ended at lies in that run's basin of
// attraction, so a descent from it would end where that run did. `ml` does not run such a
// start (ml(basins=true)). Header-only so that tests/stages can test it on analytic functions.
#pragma once

#include <Eigen/Core>
#include <bayesid/error.hpp>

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

}  // namespace bayesid::ml
