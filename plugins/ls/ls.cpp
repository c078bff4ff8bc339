// Least squares θ̂ = argmin ‖Y − Φθ‖² by a rank-revealing QR of Φ (column pivoting),
// never the normal equations: cond(Φ) instead of cond(Φ)². Rank-deficient Φ gets the
// minimum-norm solution (complete orthogonal decomposition) and a warning.
#include <fmt/format.h>

#include <Eigen/QR>
#include <bayesid/plugin.hpp>
#include <cmath>

namespace {

using Eigen::Index;

class LsStage final : public bayesid::Stage {
 public:
  explicit LsStage(double tolerance) : tolerance_(tolerance) {}

  void run(bayesid::Workspace& ws) const override {
    const bayesid::Regression& reg = ws.regression();
    const Index rows = reg.phi.rows(), c = reg.phi.cols();
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod;
    if (tolerance_ > 0) cod.setThreshold(tolerance_);
    cod.compute(reg.phi);
    const Index rank = cod.rank();
    Eigen::VectorXd theta = cod.solve(reg.y);
    if (!theta.allFinite()) throw bayesid::NumericalError("the solution is not finite", "ls");
    const double rss = (reg.y - reg.phi * theta).squaredNorm();
    const double dof = static_cast<double>(rows - rank);
    if (dof <= 0) throw bayesid::NumericalError("no residual degrees of freedom (rows ≤ rank)", "ls");
    const double sigma2 = rss / dof;

    nlohmann::json diag = {{"rank", rank}, {"parameters", c}, {"rows", rows}, {"rss", rss}};
    if (rank < c) {
      ws.warn(fmt::format("ls: the regressor matrix is rank deficient (rank {} of {}); the minimum-norm solution "
                          "is reported and no covariance",
                          rank, c));
      ws.covariance.reset();
    } else {
      // cov θ̂ = σ² (ΦᵀΦ)⁻¹ = σ² P R⁻¹ R⁻ᵀ Pᵀ from the triangular factor (a solve, not an inverse of ΦᵀΦ).
      const Eigen::MatrixXd R = cod.matrixT().topLeftCorner(c, c).triangularView<Eigen::Upper>();
      Eigen::MatrixXd Rinv = Eigen::MatrixXd::Identity(c, c);
      R.triangularView<Eigen::Upper>().solveInPlace(Rinv);
      const Eigen::MatrixXd core = Rinv * Rinv.transpose();
      const auto& perm = cod.colsPermutation();
      ws.covariance = sigma2 * (perm * core * perm.transpose());
    }
    ws.theta = std::move(theta);
    ws.sigma2 = sigma2;
    ws.diagnostics["ls"] = diag;
  }

 private:
  double tolerance_;
};

void register_components(bayesid::Registry& registry) {
  using namespace bayesid;
  Schema schema(Kind::stage, "ls", "least squares θ = argmin ‖Y − Φθ‖² (rank-revealing QR, no normal equations)");
  schema.describe(
      "Estimates θ of the model before it by a complete orthogonal decomposition of Φ (column-pivoted QR). "
      "σ² is the residual variance with N − rank degrees of freedom; the covariance σ²(ΦᵀΦ)⁻¹ comes from "
      "the triangular factor. A rank-deficient Φ gives the minimum-norm solution and a warning.");
  schema.add(param::real("tol", "rank threshold relative to the largest pivot (0 = Eigen's default, ε·c)")
                 .def(0.0)
                 .in(Range{0.0, 1.0, false, true}));
  schema.need("model").provide("estimate");
  registry.add<Stage>(schema, [](const Config& c) -> std::unique_ptr<Stage> {
    return std::make_unique<LsStage>(c.real("tol"));
  });
}

}  // namespace

BAYESID_PLUGIN("ls", "0.1.0", register_components)
