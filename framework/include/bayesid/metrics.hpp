// bayesid — goodness-of-fit indices used by the thesis.
#pragma once

#include <Eigen/Core>

namespace bayesid {

/// Impulse-response fit, thesis eq. (3.27): 100 (1 − ‖g − ĝ‖₂ / ‖g‖₂). Throws
/// DataError when g is identically zero or the lengths differ.
[[nodiscard]] double impulse_fit(const Eigen::VectorXd& g, const Eigen::VectorXd& ghat);

/// One-step-ahead coefficient of determination, thesis eq. (5.40):
/// 100 (1 − sqrt(Σ (y − ŷ)² / Σ y²)).
[[nodiscard]] double cod(const Eigen::VectorXd& y, const Eigen::VectorXd& yhat);

/// Normalised-RMSE fit (MATLAB's compare): 100 (1 − ‖y − ŷ‖ / ‖y − mean(y)‖).
[[nodiscard]] double nrmse_fit(const Eigen::VectorXd& y, const Eigen::VectorXd& yhat);

}  // namespace bayesid
