// bayesid::rbd — numerical differentiation of sampled joint signals: a causal Savitzky–Golay
// (least-squares polynomial) filter, the kind of online estimator a robot runs (iCub's
// adaptWinPolyEstimator fits a polynomial over an adaptive window of past samples; this one
// uses a fixed window). Used by the arm generator (q̇, q̈ from noisy q) and by the Panda reader
// (q̈ from measured q̇).
#pragma once

#include <Eigen/Core>

namespace bayesid::rbd {

/// Weights of a degree-min(2, window−1) least-squares polynomial fitted to `window` samples
/// spaced `dt` (oldest first) and differentiated at the newest sample: row 0 gives the first
/// derivative, row 1 the second (zero when window < 3). Exact for polynomials of that degree.
[[nodiscard]] Eigen::Matrix<double, 2, Eigen::Dynamic> causal_derivative_weights(int window, double dt);

/// The first and second derivatives of every column of `x` (rows are samples spaced `dt`):
/// at row i, the fit over rows max(0, i−window+1)..i (shorter windows at the start; the first
/// row gets 0). Returns {d, dd}, each the size of x.
struct Derivatives {
  Eigen::MatrixXd first, second;
};
[[nodiscard]] Derivatives causal_derivatives(const Eigen::Ref<const Eigen::MatrixXd>& x, int window, double dt);

}  // namespace bayesid::rbd
