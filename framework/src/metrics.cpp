#include "bayesid/metrics.hpp"

#include <fmt/format.h>

#include <cmath>

#include "bayesid/error.hpp"

namespace bayesid {

namespace {
void same_length(const Eigen::VectorXd& a, const Eigen::VectorXd& b, const char* what) {
  if (a.size() != b.size() || a.size() == 0)
    throw DataError(fmt::format("{}: lengths {} and {} differ or are zero", what, a.size(), b.size()));
}
}  // namespace

double impulse_fit(const Eigen::VectorXd& g, const Eigen::VectorXd& ghat) {
  same_length(g, ghat, "impulse-response fit");
  const double norm = g.norm();
  if (!(norm > 0)) throw DataError("the true impulse response is identically zero: its fit is undefined");
  return 100.0 * (1.0 - (g - ghat).norm() / norm);
}

double cod(const Eigen::VectorXd& y, const Eigen::VectorXd& yhat) {
  same_length(y, yhat, "COD");
  const double ss = y.squaredNorm();
  if (!(ss > 0)) throw DataError("the validation output is identically zero: COD is undefined");
  return 100.0 * (1.0 - std::sqrt((y - yhat).squaredNorm() / ss));
}

double nrmse_fit(const Eigen::VectorXd& y, const Eigen::VectorXd& yhat) {
  same_length(y, yhat, "fit");
  const double spread = (y.array() - y.mean()).matrix().norm();
  if (!(spread > 0)) throw DataError("the validation output is constant: the normalised fit is undefined");
  return 100.0 * (1.0 - (y - yhat).norm() / spread);
}

}  // namespace bayesid
