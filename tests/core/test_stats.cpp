// Sufficient statistics: the shift-structure fast path against the plain product,
// and add / remove / scale against their definitions.
#include <bayesid/core.hpp>
#include <random>

#include "support.hpp"

using namespace bayesid;
using Eigen::Index;

namespace {

Eigen::VectorXd randn(Index n, std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  Eigen::VectorXd v(n);
  for (Index i = 0; i < n; ++i) v(i) = g(rng);
  return v;
}

void check_close(const Stats& a, const Stats& b, double tol) {
  REQUIRE(a.dim() == b.dim());
  const double scale = std::max(1.0, b.R.cwiseAbs().maxCoeff());
  CHECK((a.R - b.R).cwiseAbs().maxCoeff() <= tol * scale);
  CHECK((a.r - b.r).cwiseAbs().maxCoeff() <= tol * std::max(1.0, b.r.cwiseAbs().maxCoeff()));
  CHECK(std::abs(a.yy - b.yy) <= tol * std::max(1.0, b.yy));
  CHECK(a.n == b.n);
  CHECK(std::abs(a.logdet_w - b.logdet_w) <= tol * std::max(1.0, std::abs(b.logdet_w)));
  CHECK((a.R - a.R.transpose()).cwiseAbs().maxCoeff() == 0.0);
}

}  // namespace

TEST_CASE("lagged statistics equal the plain product ΦᵀΦ (FIR, MISO, ARX, zero and dropped initial rows)") {
  std::mt19937_64 rng(11);
  struct Case {
    std::vector<Index> lags;
    Index N, first;
  };
  const std::vector<Case> cases = {{{1}, 5, 0},      {{3}, 10, 0},      {{10}, 200, 0},    {{10}, 200, 10},
                                   {{4, 7}, 60, 0},  {{4, 7}, 60, 7},   {{30, 30}, 400, 30}, {{5, 1, 3}, 50, 2},
                                   {{20}, 15, 0},    {{8}, 9, 8}};
  for (const auto& c : cases) {
    CAPTURE(c.N);
    CAPTURE(c.first);
    std::vector<LaggedSignal> signals;
    for (Index l : c.lags) signals.push_back({randn(c.N, rng), l});
    const Eigen::VectorXd y = randn(c.N, rng);
    const Regression reg = lagged_regression(signals, y, c.first);
    CHECK(reg.phi.rows() == c.N - c.first);
    check_close(lagged_statistics(signals, y, c.first), Stats::from_regression(reg), 1e-12);
  }
}

TEST_CASE("lagged regression has the FIR layout of eq. (4.4)") {
  Eigen::VectorXd u(5), y(5);
  u << 1, 2, 3, 4, 5;
  y << 9, 8, 7, 6, 5;
  const Regression reg = lagged_regression({{u, 3}}, y, 0);
  Eigen::MatrixXd expected(5, 3);
  expected << 0, 0, 0, 1, 0, 0, 2, 1, 0, 3, 2, 1, 4, 3, 2;
  CHECK(reg.phi == expected);
  CHECK(reg.y == y);
  const Regression dropped = lagged_regression({{u, 3}}, y, 3);
  CHECK(dropped.phi == expected.bottomRows(2));
}

TEST_CASE("Stats add / remove / scale follow their definitions, with multi-row blocks") {
  std::mt19937_64 rng(5);
  const Index c = 6;
  Eigen::MatrixXd phi(40, c);
  for (Index j = 0; j < c; ++j) phi.col(j) = randn(40, rng);
  const Eigen::VectorXd y = randn(40, rng);

  Stats s(c);
  for (Index t = 0; t < 40; t += 2) s.add(phi.middleRows(t, 2), y.segment(t, 2));  // blocks of 2 outputs
  check_close(s, Stats::from_regression({phi, y}), 1e-12);

  // Window: remove the first 10 rows.
  for (Index t = 0; t < 10; t += 2) s.remove(phi.middleRows(t, 2), y.segment(t, 2));
  check_close(s, Stats::from_regression({phi.bottomRows(30), y.tail(30)}), 1e-11);

  // Forgetting: W = diag(γ^(N−t)); scaling then adding equals the weighted product.
  const double gamma = 0.9;
  Stats f(c);
  Eigen::VectorXd w(40);
  for (Index t = 0; t < 40; ++t) {
    f.scale(gamma);
    f.add(phi.row(t), y.segment(t, 1));
    w(t) = std::pow(gamma, static_cast<double>(39 - t));
  }
  Stats ref(c);
  ref.R = phi.transpose() * w.asDiagonal() * phi;
  ref.r = phi.transpose() * w.asDiagonal() * y;
  ref.yy = y.dot(w.asDiagonal() * y);
  ref.n = 40;
  ref.logdet_w = w.array().log().sum();
  check_close(f, ref, 1e-12);

  CHECK_THROWS_AS(s.add(phi.topRows(2), y.head(3)), std::invalid_argument);
  CHECK_THROWS_AS(s.scale(0.0), std::invalid_argument);
  CHECK_THROWS_AS(s.add(phi.topRows(1), y.head(1), -1.0), std::invalid_argument);
}
