// The kernel plugins (kernels/tc, dc, ss, diag, sum, scaled), loaded through the registry:
// matrices against their closed forms evaluated entry by entry, symmetry and positive
// semidefiniteness, analytic gradients against central finite differences, and the
// closed-form tridiagonal inverses against dense inverses, Cholesky log-determinants and
// finite differences.
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <bayesid/error.hpp>
#include <bayesid/interfaces.hpp>
#include <bayesid/registry.hpp>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "support.hpp"

namespace {

using bayesid::Kernel;
using bayesid::Kind;
using bayesid::TridiagonalInverse;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double eps = std::numeric_limits<double>::epsilon();

std::shared_ptr<Kernel> make(const std::string& spec) {
  auto& registry = bayesid::Registry::instance();
  const auto cfg = registry.bind_text(spec, Kind::kernel);
  return registry.create<Kernel>(*cfg);
}

VectorXd vec(std::initializer_list<double> v) {
  VectorXd x(static_cast<Index>(v.size()));
  Index i = 0;
  for (double d : v) x(i++) = d;
  return x;
}

double max_abs(const MatrixXd& m) { return m.size() == 0 ? 0.0 : m.cwiseAbs().maxCoeff(); }

/// A closed form K(i, j) for 1-based lags i, j.
using Formula = std::function<double(const VectorXd& eta, int i, int j)>;

MatrixXd naive(const Formula& f, Index n, const VectorXd& eta) {
  MatrixXd K(n, n);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < n; ++j) K(i, j) = f(eta, static_cast<int>(i + 1), static_cast<int>(j + 1));
  return K;
}

double tc_formula(const VectorXd& e, int i, int j) { return e(0) * std::pow(e(1), std::max(i, j)); }
double dc_formula(const VectorXd& e, int i, int j) {
  return e(0) * std::pow(e(2), std::abs(i - j)) * std::pow(e(1), (i + j) / 2.0);
}
double ss_formula(const VectorXd& e, int i, int j) {
  const int m = std::max(i, j);
  return e(0) * (std::pow(e(1), i + j + m) / 2.0 - std::pow(e(1), 3 * m) / 6.0);
}
double diag_formula(const VectorXd& e, int i, int j) { return i == j ? e(0) : 0.0; }

/// matrix() against the formula entry by entry, exact symmetry and PSD.
void check_matrix(const Kernel& kernel, const Formula& formula, Index n, const VectorXd& eta) {
  CAPTURE(n);
  CAPTURE(eta.transpose());
  MatrixXd K;
  kernel.matrix(n, eta, K);
  REQUIRE(K.rows() == n);
  REQUIRE(K.cols() == n);
  const MatrixXd ref = naive(formula, n, eta);
  // entrywise relative: powers by repeated multiplication differ from std::pow by a few ulps per factor
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < n; ++j) {
      CAPTURE(i);
      CAPTURE(j);
      CHECK(std::abs(K(i, j) - ref(i, j)) <= 1e-12 * std::abs(ref(i, j)) + 1e-300);
    }
  CHECK(K == K.transpose());
  CHECK(K.allFinite());
  const VectorXd ev = Eigen::SelfAdjointEigenSolver<MatrixXd>(K, Eigen::EigenvaluesOnly).eigenvalues();
  CHECK(ev.minCoeff() >= -1e-12 * std::max(ev.cwiseAbs().maxCoeff(), 1e-300));
}

/// A central-difference step for hyperparameter j at eta: relative 1e-6, and at most
/// 1e-4 of the distance to either bound (the closed-form inverses blow up like
/// 1/(1−β) or 1/(1−ρ²) there, so the step must be small against that distance to keep
/// the truncation error of the difference quotient below 1e-8 relative).
double step(const Kernel& kernel, const VectorXd& eta, Index j) {
  const auto h = kernel.hyperparameters()[static_cast<std::size_t>(j)];
  const double x = eta(j);
  const double s = std::min({1e-6 * std::max(std::abs(x), 0.1), 1e-4 * (x - h.lower), 1e-4 * (h.upper - x)});
  REQUIRE(s > 1e-13);  // the test point must be inside the box
  return s;
}

/// gradient() against central differences of matrix(), to 1e-6 relative (plus the
/// roundoff floor of the difference quotient, ~ε·|K|/h).
void check_gradient(const Kernel& kernel, Index n, const VectorXd& eta) {
  CAPTURE(n);
  CAPTURE(eta.transpose());
  const auto p = static_cast<Index>(kernel.hyperparameters().size());
  REQUIRE(eta.size() == p);
  std::vector<MatrixXd> dK;
  kernel.gradient(n, eta, dK);
  REQUIRE(static_cast<Index>(dK.size()) == p);
  MatrixXd K, Kp, Km;
  kernel.matrix(n, eta, K);
  for (Index j = 0; j < p; ++j) {
    CAPTURE(j);
    REQUIRE(dK[static_cast<std::size_t>(j)].rows() == n);
    REQUIRE(dK[static_cast<std::size_t>(j)].cols() == n);
    const double h = step(kernel, eta, j);
    VectorXd ep = eta, em = eta;
    ep(j) += h;
    em(j) -= h;
    kernel.matrix(n, ep, Kp);
    kernel.matrix(n, em, Km);
    const MatrixXd fd = (Kp - Km) / (2.0 * h);
    const MatrixXd& an = dK[static_cast<std::size_t>(j)];
    CHECK(max_abs(fd - an) <= 1e-6 * max_abs(an) + 100.0 * eps * max_abs(K) / h);
  }
}

MatrixXd tridiagonal(const VectorXd& diag, const VectorXd& sub) {
  MatrixXd T = diag.asDiagonal();
  if (sub.size() > 0) {
    T.diagonal(-1) = sub;
    T.diagonal(1) = sub;
  }
  return T;
}

/// tridiagonal_inverse() at eta: K·K⁻¹ = I, log det against an LLT, the derivatives
/// against −K⁻¹ ∂K K⁻¹ and tr(K⁻¹ ∂K) (dense), and against central differences of the
/// closed form itself. `dense` says whether K is well enough conditioned for the dense checks.
void check_tridiagonal(const Kernel& kernel, Index n, const VectorXd& eta, bool dense = true) {
  CAPTURE(n);
  CAPTURE(eta.transpose());
  const auto p = static_cast<Index>(kernel.hyperparameters().size());
  TridiagonalInverse t;
  REQUIRE(kernel.tridiagonal_inverse(n, eta, t));
  REQUIRE(t.diag.size() == n);
  REQUIRE(t.sub.size() == n - 1);
  REQUIRE(static_cast<Index>(t.ddiag.size()) == p);
  REQUIRE(static_cast<Index>(t.dsub.size()) == p);
  REQUIRE(t.dlogdet.size() == p);
  for (Index j = 0; j < p; ++j) {
    REQUIRE(t.ddiag[static_cast<std::size_t>(j)].size() == n);
    REQUIRE(t.dsub[static_cast<std::size_t>(j)].size() == n - 1);
  }
  const MatrixXd Kinv = tridiagonal(t.diag, t.sub);
  MatrixXd K;
  kernel.matrix(n, eta, K);

  if (dense) {
    CHECK(max_abs(K * Kinv - MatrixXd::Identity(n, n)) <= 1e-10);
    const Eigen::LLT<MatrixXd> llt(K);
    REQUIRE(llt.info() == Eigen::Success);
    const double logdet = 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
    CHECK(std::abs(t.logdet - logdet) <= 1e-10 * std::max(1.0, std::abs(logdet)));

    std::vector<MatrixXd> dK;
    kernel.gradient(n, eta, dK);
    for (Index j = 0; j < p; ++j) {
      CAPTURE(j);
      const auto js = static_cast<std::size_t>(j);
      const MatrixXd dense_dinv = -Kinv * dK[js] * Kinv;  // ∂K⁻¹ = −K⁻¹ ∂K K⁻¹
      const MatrixXd closed = tridiagonal(t.ddiag[js], t.dsub[js]);
      CHECK(max_abs(closed - dense_dinv) <= 1e-9 * std::max(max_abs(dense_dinv), max_abs(Kinv)));
      const double tr = (Kinv * dK[js]).trace();  // ∂ log det K = tr(K⁻¹ ∂K)
      CHECK(std::abs(t.dlogdet(j) - tr) <= 1e-9 * std::max(1.0, std::abs(tr)));
    }
  }

  // central differences of the closed form
  for (Index j = 0; j < p; ++j) {
    CAPTURE(j);
    const auto js = static_cast<std::size_t>(j);
    const double h = step(kernel, eta, j);
    VectorXd ep = eta, em = eta;
    ep(j) += h;
    em(j) -= h;
    TridiagonalInverse tp, tm;
    REQUIRE(kernel.tridiagonal_inverse(n, ep, tp));
    REQUIRE(kernel.tridiagonal_inverse(n, em, tm));
    const double floor = 100.0 * eps * max_abs(t.diag) / h;
    const VectorXd fd_diag = (tp.diag - tm.diag) / (2.0 * h);
    CHECK(max_abs(fd_diag - t.ddiag[js]) <= 1e-6 * max_abs(t.ddiag[js]) + floor);
    if (n > 1) {
      const VectorXd fd_sub = (tp.sub - tm.sub) / (2.0 * h);
      CHECK(max_abs(fd_sub - t.dsub[js]) <= 1e-6 * max_abs(t.dsub[js]) + floor);
    }
    const double fd_logdet = (tp.logdet - tm.logdet) / (2.0 * h);
    CHECK(std::abs(fd_logdet - t.dlogdet(j)) <=
          1e-6 * std::abs(t.dlogdet(j)) + 100.0 * eps * std::max(1.0, std::abs(t.logdet)) / h);
  }
}

bool has_tridiagonal(const Kernel& kernel, Index n, const VectorXd& eta) {
  TridiagonalInverse t;
  return kernel.tridiagonal_inverse(n, eta, t);
}

const std::vector<Index> sizes = {1, 2, 7, 25};

}  // namespace

// ------------------------------------------------------------------ schemas

TEST_CASE("every kernel is registered with a documented schema and sensible hyperparameters") {
  auto& registry = bayesid::Registry::instance();
  for (const char* name : {"tc", "dc", "ss", "diag", "sum", "scaled"}) {
    CAPTURE(name);
    const auto* entry = registry.find(Kind::kernel, name);
    REQUIRE(entry != nullptr);
    CHECK(!entry->schema.summary.empty());
    CHECK(!entry->schema.doc.empty());
    for (const auto& p : entry->schema.params) CHECK(!p.doc.empty());
  }
  for (const char* spec : {"tc", "dc", "ss", "diag", "sum(kernels=[tc, dc])", "scaled(kernel=dc, factor=2.0)"}) {
    CAPTURE(spec);
    const auto kernel = make(spec);
    for (const auto& h : kernel->hyperparameters()) {
      CAPTURE(h.name);
      CHECK(bayesid::valid_name(h.name));
      CHECK(!h.doc.empty());
      CHECK(h.lower < h.upper);
      CHECK(h.initial > h.lower);  // strictly inside: the optimiser starts where K is nonsingular
      CHECK(h.initial < h.upper);
    }
  }
  const auto dc = make("dc")->hyperparameters();
  REQUIRE(dc.size() == 3);
  CHECK(dc[0].name == "c");
  CHECK(dc[0].log);
  CHECK(dc[0].magnitude);
  CHECK(!dc[1].magnitude);
  CHECK(dc[1].name == "lambda");
  CHECK(dc[1].lower == 0.0);
  CHECK(dc[1].upper == 1.0);
  CHECK(dc[2].name == "rho");
  CHECK(dc[2].lower == -1.0);
  CHECK(dc[2].upper == 1.0);
}

// ------------------------------------------------------------------ tc

TEST_CASE("tc: matrix matches λ β^max(i,j), is symmetric and PSD, also on the boundary") {
  const auto k = make("tc");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({2.5, 0.999}), vec({1e-3, 0.01}), vec({1, 1}),
                            vec({1, 0}), vec({0, 0.7}), vec({4, 1e-3})})
      check_matrix(*k, tc_formula, n, eta);
}

TEST_CASE("tc: gradient matches central differences") {
  const auto k = make("tc");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({2.5, 0.999}), vec({1e-3, 0.01}), vec({7, 0.2})})
      check_gradient(*k, n, eta);
}

TEST_CASE("tc: tridiagonal inverse, log det and their derivatives") {
  const auto k = make("tc");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({2.5, 0.99}), vec({7, 0.8})})
      check_tridiagonal(*k, n, eta);
  // badly conditioned but representable: the closed form still holds (checked by differences)
  check_tridiagonal(*k, 25, vec({1e-3, 0.05}), false);
  check_tridiagonal(*k, 25, vec({1, 0.999999}), false);
}

TEST_CASE("tc: tridiagonal inverse declines singular and unrepresentable K") {
  const auto k = make("tc");
  for (Index n : {2, 7}) {
    CAPTURE(n);
    CHECK_FALSE(has_tridiagonal(*k, n, vec({0, 0.9})));
    CHECK_FALSE(has_tridiagonal(*k, n, vec({1, 0})));
    CHECK_FALSE(has_tridiagonal(*k, n, vec({1, 1})));
    CHECK_FALSE(has_tridiagonal(*k, n, vec({1, 1.5})));  // outside the box: not a covariance
  }
  // n = 1: K = λβ, singular only when λβ = 0; β = 1 is fine
  CHECK_FALSE(has_tridiagonal(*k, 1, vec({0, 0.9})));
  CHECK_FALSE(has_tridiagonal(*k, 1, vec({1, 0})));
  TridiagonalInverse t;
  REQUIRE(k->tridiagonal_inverse(1, vec({2, 1}), t));
  CHECK(t.diag(0) == doctest::Approx(0.5));
  CHECK(t.logdet == doctest::Approx(std::log(2.0)));
  // 1/D_n = 1/(λ β^n) would exceed the 1e150 range: β^n = 1e-400 underflows
  CHECK_FALSE(has_tridiagonal(*k, 200, vec({1, 0.01})));
  CHECK(has_tridiagonal(*k, 50, vec({1, 0.01})));
}

// ------------------------------------------------------------------ dc

TEST_CASE("dc: matrix matches c ρ^|i−j| λ^((i+j)/2), is symmetric and PSD, also on the boundary") {
  const auto k = make("dc");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9, 0.5}), vec({0.3, 0.6, -0.7}), vec({2, 0.999, 0.999}), vec({1, 0.5, -0.999}),
                            vec({1, 1, 1}), vec({1, 1, -1}), vec({1, 0.8, 0}), vec({0, 0.5, 0.5}), vec({1, 0, 0.5}),
                            vec({5, 0.01, 0.3})})
      check_matrix(*k, dc_formula, n, eta);
}

TEST_CASE("dc: gradient matches central differences") {
  const auto k = make("dc");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9, 0.5}), vec({0.3, 0.6, -0.7}), vec({2, 0.999, 0.999}), vec({1, 0.5, -0.999}),
                            vec({1, 0.8, 0}), vec({5, 0.01, 0.3})})
      check_gradient(*k, n, eta);
}

TEST_CASE("dc: tridiagonal inverse, log det and their derivatives") {
  const auto k = make("dc");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9, 0.5}), vec({0.3, 0.6, -0.7}), vec({2, 0.95, 0.9}), vec({1, 0.8, 0})})
      check_tridiagonal(*k, n, eta);
  check_tridiagonal(*k, 25, vec({1, 0.05, 0.3}), false);
  check_tridiagonal(*k, 25, vec({1, 0.9, 0.99999}), false);
}

TEST_CASE("dc: tridiagonal inverse declines singular and unrepresentable K") {
  const auto k = make("dc");
  for (Index n : {2, 7}) {
    CAPTURE(n);
    CHECK_FALSE(has_tridiagonal(*k, n, vec({0, 0.9, 0.5})));
    CHECK_FALSE(has_tridiagonal(*k, n, vec({1, 0, 0.5})));
    CHECK_FALSE(has_tridiagonal(*k, n, vec({1, 0.9, 1})));
    CHECK_FALSE(has_tridiagonal(*k, n, vec({1, 0.9, -1})));
  }
  // n = 1: K = cλ, ρ plays no part
  CHECK_FALSE(has_tridiagonal(*k, 1, vec({0, 0.9, 0.5})));
  CHECK_FALSE(has_tridiagonal(*k, 1, vec({1, 0, 0.5})));
  TridiagonalInverse t;
  REQUIRE(k->tridiagonal_inverse(1, vec({2, 0.5, 1}), t));
  CHECK(t.diag(0) == doctest::Approx(1.0));
  CHECK(t.dlogdet(2) == 0.0);
  CHECK_FALSE(has_tridiagonal(*k, 200, vec({1, 0.001, 0.5})));  // λ^200 = 1e-600
}

TEST_CASE("dc with ρ = √λ is the tc kernel") {
  const auto dc = make("dc");
  const auto tc = make("tc");
  MatrixXd a, b;
  dc->matrix(20, vec({1.7, 0.81, 0.9}), a);
  tc->matrix(20, vec({1.7, 0.81}), b);
  CHECK(max_abs(a - b) <= 1e-13 * max_abs(b));
  TridiagonalInverse ta, tb;
  REQUIRE(dc->tridiagonal_inverse(20, vec({1.7, 0.81, 0.9}), ta));
  REQUIRE(tc->tridiagonal_inverse(20, vec({1.7, 0.81}), tb));
  CHECK(max_abs(ta.diag - tb.diag) <= 1e-11 * max_abs(tb.diag));
  CHECK(max_abs(ta.sub - tb.sub) <= 1e-11 * max_abs(tb.diag));
  CHECK(ta.logdet == doctest::Approx(tb.logdet).epsilon(1e-12));
}

// ------------------------------------------------------------------ ss

TEST_CASE("ss: matrix matches the stable-spline formula, is symmetric and PSD, also on the boundary") {
  const auto k = make("ss");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({2.5, 0.999}), vec({1e-3, 0.01}), vec({1, 1}),
                            vec({1, 0}), vec({0, 0.7})})
      check_matrix(*k, ss_formula, n, eta);
}

TEST_CASE("ss: gradient matches central differences, and it has no tridiagonal inverse") {
  const auto k = make("ss");
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({2.5, 0.999}), vec({1e-3, 0.01})})
      check_gradient(*k, n, eta);
  CHECK_FALSE(has_tridiagonal(*k, 10, vec({1, 0.9})));
}

TEST_CASE("ss with n = 1 is λβ³/3") {
  const auto k = make("ss");
  MatrixXd K;
  k->matrix(1, vec({2, 0.5}), K);
  REQUIRE(K.size() == 1);
  CHECK(K(0, 0) == doctest::Approx(2.0 * 0.125 / 3.0));
  check_gradient(*k, 1, vec({2, 0.5}));
}

// ------------------------------------------------------------------ diag

TEST_CASE("diag: matrix, gradient and tridiagonal inverse of λI") {
  const auto k = make("diag");
  for (Index n : sizes) {
    for (const auto& eta : {vec({1}), vec({1e-8}), vec({3}), vec({0})}) check_matrix(*k, diag_formula, n, eta);
    for (const auto& eta : {vec({1}), vec({1e-4}), vec({3})}) {
      check_gradient(*k, n, eta);
      check_tridiagonal(*k, n, eta);
    }
    CHECK_FALSE(has_tridiagonal(*k, n, vec({0})));
  }
}

// ------------------------------------------------------------------ sum

TEST_CASE("sum: hyperparameters are the components', prefixed k1., k2., ...") {
  const auto k = make("sum(kernels=[tc, dc])");
  const auto h = k->hyperparameters();
  std::vector<std::string> names;
  for (const auto& x : h) names.push_back(x.name);
  CHECK(names == std::vector<std::string>{"k1.lambda", "k1.beta", "k2.c", "k2.lambda", "k2.rho"});
  const auto tc = make("tc")->hyperparameters();
  const auto dc = make("dc")->hyperparameters();
  for (std::size_t i = 0; i < 2; ++i) {
    CHECK(h[i].lower == tc[i].lower);
    CHECK(h[i].upper == tc[i].upper);
    CHECK(h[i].initial == tc[i].initial);
    CHECK(h[i].magnitude == tc[i].magnitude);
    CHECK(h[i].log == tc[i].log);
  }
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(h[2 + i].lower == dc[i].lower);
    CHECK(h[2 + i].upper == dc[i].upper);
    CHECK(h[2 + i].initial == dc[i].initial);
    CHECK(h[2 + i].magnitude == dc[i].magnitude);
    CHECK(h[2 + i].log == dc[i].log);
  }
  std::vector<std::string> nested;
  for (const auto& x : make("sum(kernels=[sum(kernels=[tc, diag]), ss])")->hyperparameters()) nested.push_back(x.name);
  CHECK(nested == std::vector<std::string>{"k1.k1.lambda", "k1.k1.beta", "k1.k2.lambda", "k2.lambda", "k2.beta"});
}

TEST_CASE("sum: matrix and gradient are the sums and concatenations of the parts") {
  const auto sum = make("sum(kernels=[tc, dc, diag])");
  const auto tc = make("tc");
  const auto dc = make("dc");
  const auto dg = make("diag");
  const Formula formula = [](const VectorXd& e, int i, int j) {
    return tc_formula(e.segment(0, 2), i, j) + dc_formula(e.segment(2, 3), i, j) + diag_formula(e.segment(5, 1), i, j);
  };
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9, 0.5, 0.8, 0.6, 0.1}), vec({0.2, 0.999, 2, 0.3, -0.9, 1e-3}),
                            vec({1, 1, 1, 1, 1, 0})}) {
      CAPTURE(n);
      check_matrix(*sum, formula, n, eta);
      MatrixXd K, a, b, c;
      sum->matrix(n, eta, K);
      tc->matrix(n, eta.segment(0, 2), a);
      dc->matrix(n, eta.segment(2, 3), b);
      dg->matrix(n, eta.segment(5, 1), c);
      CHECK(max_abs(K - (a + b + c)) <= 4 * eps * max_abs(K));
    }
  for (Index n : sizes)
    for (const auto& eta : {vec({1, 0.9, 0.5, 0.8, 0.6, 0.1}), vec({0.2, 0.99, 2, 0.3, -0.9, 1e-3})}) {
      check_gradient(*sum, n, eta);
      std::vector<MatrixXd> dK, da, db, dc2;
      sum->gradient(n, eta, dK);
      tc->gradient(n, eta.segment(0, 2), da);
      dc->gradient(n, eta.segment(2, 3), db);
      dg->gradient(n, eta.segment(5, 1), dc2);
      REQUIRE(dK.size() == 6);
      CHECK(dK[0] == da[0]);
      CHECK(dK[1] == da[1]);
      CHECK(dK[2] == db[0]);
      CHECK(dK[3] == db[1]);
      CHECK(dK[4] == db[2]);
      CHECK(dK[5] == dc2[0]);
    }
}

TEST_CASE("sum: a tridiagonal inverse only for a single component") {
  CHECK_FALSE(has_tridiagonal(*make("sum(kernels=[tc, dc])"), 10, vec({1, 0.9, 1, 0.8, 0.5})));
  CHECK_FALSE(has_tridiagonal(*make("sum(kernels=[tc, diag])"), 10, vec({1, 0.9, 0.1})));
  const auto single = make("sum(kernels=[tc])");
  check_tridiagonal(*single, 10, vec({1, 0.9}));
  TridiagonalInverse a, b;
  REQUIRE(single->tridiagonal_inverse(10, vec({1, 0.9}), a));
  REQUIRE(make("tc")->tridiagonal_inverse(10, vec({1, 0.9}), b));
  CHECK(a.diag == b.diag);
  CHECK(a.logdet == b.logdet);
}

// ------------------------------------------------------------------ scaled

TEST_CASE("scaled: factor · base for matrix, gradient and tridiagonal inverse") {
  const auto scaled = make("scaled(kernel=tc, factor=2.5)");
  const auto tc = make("tc");
  CHECK(scaled->hyperparameters().size() == 2);
  CHECK(scaled->hyperparameters()[0].name == "lambda");
  CHECK(scaled->hyperparameters()[1].name == "beta");
  const Formula formula = [](const VectorXd& e, int i, int j) { return 2.5 * tc_formula(e, i, j); };
  for (Index n : sizes) {
    CAPTURE(n);
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({1, 1}), vec({0, 0.5})}) {
      check_matrix(*scaled, formula, n, eta);
      MatrixXd K, B;
      scaled->matrix(n, eta, K);
      tc->matrix(n, eta, B);
      CHECK(max_abs(K - 2.5 * B) <= 2 * eps * max_abs(K));
    }
    for (const auto& eta : {vec({1, 0.9}), vec({0.3, 0.5}), vec({2, 0.99})}) {
      check_gradient(*scaled, n, eta);
      check_tridiagonal(*scaled, n, eta);
      std::vector<MatrixXd> dK, dB;
      scaled->gradient(n, eta, dK);
      tc->gradient(n, eta, dB);
      for (std::size_t j = 0; j < 2; ++j) CHECK(max_abs(dK[j] - 2.5 * dB[j]) <= 2 * eps * max_abs(dK[j]));
      TridiagonalInverse ts, tb;
      REQUIRE(scaled->tridiagonal_inverse(n, eta, ts));
      REQUIRE(tc->tridiagonal_inverse(n, eta, tb));
      CHECK(max_abs(ts.diag - tb.diag / 2.5) <= 2 * eps * max_abs(ts.diag));
      CHECK(ts.logdet == doctest::Approx(tb.logdet + static_cast<double>(n) * std::log(2.5)));
      CHECK(max_abs(ts.dlogdet - tb.dlogdet) == 0.0);
    }
    CHECK_FALSE(has_tridiagonal(*scaled, n, vec({0, 0.9})));
    CHECK_FALSE(has_tridiagonal(*scaled, n, vec({1, 0})));
  }
  CHECK_FALSE(has_tridiagonal(*scaled, 7, vec({1, 1})));
  CHECK_FALSE(has_tridiagonal(*make("scaled(kernel=ss, factor=3)"), 7, vec({1, 0.9})));
  check_tridiagonal(*make("scaled(kernel=dc, factor=0.1)"), 7, vec({1, 0.8, 0.4}));
}

// ------------------------------------------------------------------ binding

TEST_CASE("binding errors are spec errors pointing at the bad value") {
  auto& registry = bayesid::Registry::instance();
  try {
    (void)registry.bind_text("sum(kernels=[])", Kind::kernel);
    FAIL("sum(kernels=[]) was accepted");
  } catch (const bayesid::SpecError& e) {
    CHECK(e.message().find("kernels") != std::string::npos);
    CHECK(e.position() == std::string("sum(kernels=").size());
  }
  for (const std::string spec : {"scaled(factor=0)", "scaled(kernel=tc, factor=-1.5)"}) {
    CAPTURE(spec);
    try {
      (void)registry.bind_text(spec, Kind::kernel);
      FAIL("accepted");
    } catch (const bayesid::SpecError& e) {
      CHECK(e.message().find("factor") != std::string::npos);
      CHECK(e.position() == spec.find("factor=") + std::string("factor=").size());
    }
  }
  CHECK_THROWS_AS((void)registry.bind_text("sum(kernels=[tc, nope])", Kind::kernel), bayesid::SpecError);
  CHECK_THROWS_AS((void)registry.bind_text("scaled(kernel=fir)", Kind::kernel), bayesid::SpecError);
  CHECK_NOTHROW((void)make("scaled(kernel=tc, factor=2.0)"));
  CHECK_NOTHROW((void)make("sum(kernels=[tc])"));
}
