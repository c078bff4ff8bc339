#include <cmath>

#include "test_kernels.hpp"

namespace bayesid::test {

namespace {

using Eigen::Index;

class Ar1 final : public Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{"lambda", 0.0, HUGE_VAL, 1.0, true, true, "scale"}, Hyper{"rho", -1.0, 1.0, 0.5, false, false, "correlation"}};
  }
  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    K.resize(n, n);
    for (Index i = 0; i < n; ++i)
      for (Index j = 0; j < n; ++j) K(i, j) = eta(0) * std::pow(eta(1), static_cast<double>(std::abs(i - j)));
  }
  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    dK.assign(2, Eigen::MatrixXd(n, n));
    for (Index i = 0; i < n; ++i)
      for (Index j = 0; j < n; ++j) {
        const double d = static_cast<double>(std::abs(i - j));
        dK[0](i, j) = std::pow(eta(1), d);
        dK[1](i, j) = d == 0 ? 0.0 : eta(0) * d * std::pow(eta(1), d - 1);
      }
  }
  bool tridiagonal_inverse(Index n, const Eigen::VectorXd& eta, TridiagonalInverse& out) const override {
    const double lambda = eta(0), rho = eta(1);
    if (!(lambda > 0) || !(std::abs(rho) < 1)) return false;
    const double q = 1 - rho * rho, a = 1 / (lambda * q);
    const double da_dl = -a / lambda, da_dr = a * 2 * rho / q;
    Eigen::VectorXd e = Eigen::VectorXd::Constant(n, 1 + rho * rho), de = Eigen::VectorXd::Constant(n, 2 * rho);
    e(0) = e(n - 1) = 1;
    de(0) = de(n - 1) = 0;
    if (n == 1) e(0) = q, de(0) = -2 * rho;  // a 1×1 K = λ: K⁻¹ = 1/λ = a q
    out.diag = a * e;
    out.sub = Eigen::VectorXd::Constant(std::max<Index>(n - 1, 0), -a * rho);
    out.logdet = static_cast<double>(n) * std::log(lambda) + static_cast<double>(n - 1) * std::log(q);
    out.ddiag = {da_dl * e, da_dr * e + a * de};
    out.dsub = {Eigen::VectorXd::Constant(out.sub.size(), -da_dl * rho),
                Eigen::VectorXd::Constant(out.sub.size(), -(da_dr * rho + a))};
    out.dlogdet = Eigen::Vector2d(static_cast<double>(n) / lambda, -2 * rho * static_cast<double>(n - 1) / q);
    return true;
  }
};

class Se final : public Kernel {
 public:
  std::vector<Hyper> hyperparameters() const override {
    return {Hyper{"lambda", 0.0, HUGE_VAL, 1.0, true, true, "scale"}, Hyper{"ell", 0.1, 50.0, 3.0, false, false, "length"}};
  }
  void matrix(Index n, const Eigen::VectorXd& eta, Eigen::MatrixXd& K) const override {
    K.resize(n, n);
    for (Index i = 0; i < n; ++i)
      for (Index j = 0; j < n; ++j) {
        const double d = static_cast<double>(i - j);
        K(i, j) = eta(0) * std::exp(-d * d / (2 * eta(1) * eta(1)));
      }
  }
  void gradient(Index n, const Eigen::VectorXd& eta, std::vector<Eigen::MatrixXd>& dK) const override {
    dK.assign(2, Eigen::MatrixXd(n, n));
    for (Index i = 0; i < n; ++i)
      for (Index j = 0; j < n; ++j) {
        const double d2 = static_cast<double>((i - j) * (i - j)), e = std::exp(-d2 / (2 * eta(1) * eta(1)));
        dK[0](i, j) = e;
        dK[1](i, j) = eta(0) * e * d2 / (eta(1) * eta(1) * eta(1));
      }
  }
};

}  // namespace

std::shared_ptr<const Kernel> ar1_kernel() { return std::make_shared<Ar1>(); }
std::shared_ptr<const Kernel> se_kernel() { return std::make_shared<Se>(); }

}  // namespace bayesid::test
