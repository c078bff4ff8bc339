// Optimizer::minimize_least_squares: `ceres` (Levenberg–Marquardt) against closed forms,
// with a finite-difference check of the Jacobians the problems supply; optimizers
// without a least-squares solver refuse clearly.
#include <Eigen/QR>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/registry.hpp>
#include <bayesid/testing.hpp>
#include <cmath>
#include <random>

#include "support.hpp"

namespace {

using bayesid::LeastSquaresObjective;
using bayesid::Optimizer;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

std::shared_ptr<Optimizer> make(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  const auto config = registry.bind_text(spec, bayesid::Kind::optimizer);
  return registry.create<Optimizer>(*config);
}

// The Jacobian of a problem against central differences of each residual.
void check_jacobian(const LeastSquaresObjective& p, const VectorXd& x) {
  VectorXd r;
  MatrixXd J;
  REQUIRE(p.evaluate(x, r, &J));
  for (Index i = 0; i < p.residuals; ++i) {
    const auto ri = [&](const VectorXd& z) {
      VectorXd rr;
      MatrixXd* none = nullptr;
      REQUIRE(p.evaluate(z, rr, none));
      return rr(i);
    };
    const VectorXd fd = bayesid::testing::finite_difference(ri, x);
    for (Index j = 0; j < p.dim; ++j) CHECK(bayesid::testing::close(J(i, j), fd(j), 1e-7));
  }
}

}  // namespace

TEST_CASE("ceres least squares: a linear problem gives the QR solution") {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  MatrixXd A(40, 5);
  VectorXd b(40);
  for (Index i = 0; i < A.size(); ++i) A.data()[i] = normal(rng);
  for (Index i = 0; i < b.size(); ++i) b(i) = normal(rng);
  LeastSquaresObjective p;
  p.residuals = 40;
  p.dim = 5;
  p.evaluate = [&](const VectorXd& x, VectorXd& r, MatrixXd* J) {
    r = A * x - b;
    if (J) *J = A;
    return true;
  };
  check_jacobian(p, VectorXd::Ones(5));
  const auto opt = make("ceres");
  REQUIRE(opt->solves_least_squares());
  const auto res = opt->minimize_least_squares(p, VectorXd::Zero(5));
  const VectorXd exact = A.colPivHouseholderQr().solve(b);
  CHECK((res.x - exact).norm() <= 1e-8 * exact.norm());
  CHECK(res.value == doctest::Approx((A * exact - b).squaredNorm()).epsilon(1e-10));
  CHECK(res.converged);
  CHECK(res.iterations >= 1);
}

TEST_CASE("ceres least squares: a nonlinear exponential fit, Rosenbrock, bounds") {
  // y = a·exp(−k t) + c sampled without noise: the minimum is the generating point, value 0.
  const VectorXd t = VectorXd::LinSpaced(30, 0.0, 3.0);
  const double a = 2.0, k = 1.3, c = -0.4;
  const VectorXd y = (a * (-k * t.array()).exp() + c).matrix();
  LeastSquaresObjective p;
  p.residuals = 30;
  p.dim = 3;
  p.evaluate = [&](const VectorXd& x, VectorXd& r, MatrixXd* J) {
    const Eigen::ArrayXd e = (-x(1) * t.array()).exp();
    r = (x(0) * e + x(2)).matrix() - y;
    if (J) {
      J->resize(30, 3);
      J->col(0) = e.matrix();
      J->col(1) = (-x(0) * t.array() * e).matrix();
      J->col(2).setOnes();
    }
    return true;
  };
  check_jacobian(p, (VectorXd(3) << 1.0, 0.5, 0.0).finished());
  const auto opt = make("ceres");
  const auto res = opt->minimize_least_squares(p, (VectorXd(3) << 1.0, 0.5, 0.0).finished());
  CHECK(res.x(0) == doctest::Approx(a).epsilon(1e-7));
  CHECK(res.x(1) == doctest::Approx(k).epsilon(1e-7));
  CHECK(res.x(2) == doctest::Approx(c).epsilon(1e-7));
  CHECK(res.value < 1e-14);

  // Rosenbrock as residuals r = (10(x₂ − x₁²), 1 − x₁): minimum (1, 1).
  LeastSquaresObjective rb;
  rb.residuals = 2;
  rb.dim = 2;
  rb.evaluate = [](const VectorXd& x, VectorXd& r, MatrixXd* J) {
    r.resize(2);
    r << 10 * (x(1) - x(0) * x(0)), 1 - x(0);
    if (J) {
      J->resize(2, 2);
      *J << -20 * x(0), 10, -1, 0;
    }
    return true;
  };
  check_jacobian(rb, (VectorXd(2) << -1.2, 1.0).finished());
  const auto r2 = opt->minimize_least_squares(rb, (VectorXd(2) << -1.2, 1.0).finished());
  CHECK(r2.x(0) == doctest::Approx(1.0).epsilon(1e-8));
  CHECK(r2.x(1) == doctest::Approx(1.0).epsilon(1e-8));
  CHECK(r2.converged);
  CHECK(!r2.iteration_limit);
  // One iteration is not enough from there: the result says it stopped at its limit.
  const auto r1 = make("ceres(max_iterations=1)")->minimize_least_squares(rb, (VectorXd(2) << -1.2, 1.0).finished());
  CHECK(!r1.converged);
  CHECK(r1.iteration_limit);

  // A bound that binds: min (x − 3)² + (y + 1)² with x ≤ 1, y ≥ 0 → (1, 0), value 5.
  LeastSquaresObjective bx;
  bx.residuals = 2;
  bx.dim = 2;
  bx.evaluate = [](const VectorXd& x, VectorXd& r, MatrixXd* J) {
    r = (VectorXd(2) << x(0) - 3, x(1) + 1).finished();
    if (J) *J = MatrixXd::Identity(2, 2);
    return true;
  };
  bx.lower = (VectorXd(2) << -HUGE_VAL, 0.0).finished();
  bx.upper = (VectorXd(2) << 1.0, HUGE_VAL).finished();
  const auto r3 = opt->minimize_least_squares(bx, (VectorXd(2) << -2.0, 4.0).finished());
  CHECK(r3.x(0) == doctest::Approx(1.0).epsilon(1e-9));
  CHECK(std::abs(r3.x(1)) < 1e-9);
  CHECK(r3.value == doctest::Approx(5.0).epsilon(1e-9));
}

TEST_CASE("ceres least squares: declined points shorten the step, every iterate stays admissible") {
  // min (x − 5)² where the problem declines x > 2 (as pem declines an unstable F).
  int declined_after_accept = 0;
  double best = -HUGE_VAL;
  LeastSquaresObjective p;
  p.residuals = 1;
  p.dim = 1;
  p.evaluate = [&](const VectorXd& x, VectorXd& r, MatrixXd* J) {
    if (x(0) > 2.0) {
      ++declined_after_accept;
      return false;
    }
    best = std::max(best, x(0));
    r = VectorXd::Constant(1, x(0) - 5.0);
    if (J) *J = MatrixXd::Ones(1, 1);
    return true;
  };
  const auto res = make("ceres")->minimize_least_squares(p, VectorXd::Zero(1));
  CHECK(declined_after_accept > 0);
  CHECK(res.x(0) <= 2.0);
  CHECK(res.x(0) > 1.9);  // it went right up to the wall
  CHECK(res.value == doctest::Approx((res.x(0) - 5.0) * (res.x(0) - 5.0)));

  // A start the problem declines is a NumericalError, never a silent result.
  CHECK_THROWS_AS((void)make("ceres")->minimize_least_squares(p, VectorXd::Constant(1, 3.0)), bayesid::NumericalError);
}

TEST_CASE("an optimizer without a least-squares solver says so") {
  const auto ipopt = make("ipopt");
  CHECK_FALSE(ipopt->solves_least_squares());
  LeastSquaresObjective p;
  p.residuals = 1;
  p.dim = 1;
  p.evaluate = [](const VectorXd& x, VectorXd& r, MatrixXd*) {
    r = x;
    return true;
  };
  try {
    (void)ipopt->minimize_least_squares(p, VectorXd::Zero(1));
    FAIL("no exception");
  } catch (const bayesid::PluginError& e) {
    CHECK(std::string(e.what()).find("does not solve least-squares problems") != std::string::npos);
  }
}
