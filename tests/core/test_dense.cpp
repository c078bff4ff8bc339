// The dense kernels of the numerical core (bayesid/dense.hpp, through OpenBLAS) against
// Eigen's own: Cholesky, triangular inverse, solves and LᵀL, at the sizes where the
// recursive blocking changes shape (1, the leaf size 16 and its neighbours, odd sizes,
// c = 80, 100), on blocks of larger matrices (a leading dimension ≠ c), and the failures.
#include <bayesid/dense.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cstring>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "support.hpp"

using Eigen::Index;
using Eigen::MatrixXd;

namespace {

// A well-conditioned SPD matrix XᵀX + cI of size n.
MatrixXd spd(Index n, std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  MatrixXd X(2 * n + 3, n);
  for (Index j = 0; j < n; ++j)
    for (Index i = 0; i < X.rows(); ++i) X(i, j) = g(rng);
  MatrixXd A = X.transpose() * X;
  A.diagonal().array() += static_cast<double>(n);
  return A;
}

double rel(const MatrixXd& a, const MatrixXd& b) { return (a - b).norm() / std::max(1e-300, b.norm()); }

}  // namespace

TEST_CASE("dense: Cholesky, inverse, solves and LᵀL equal Eigen's at every blocking size, on strided blocks") {
  std::mt19937_64 rng(17);
  for (Index n : {1, 2, 15, 16, 17, 31, 33, 80, 100, 129}) {
    CAPTURE(n);
    const MatrixXd A = spd(n, rng);
    const MatrixXd Lref = A.llt().matrixL();
    // In the top-left corner of a larger matrix, whose other entries must stay untouched.
    MatrixXd big = MatrixXd::Constant(n + 5, n + 3, 7.0);
    big.topLeftCorner(n, n) = A;
    big.topLeftCorner(n, n).triangularView<Eigen::StrictlyUpper>().setConstant(-3.0);  // never read
    REQUIRE(bayesid::dense::cholesky_lower(big.topLeftCorner(n, n)));
    const MatrixXd L = big.topLeftCorner(n, n).triangularView<Eigen::Lower>();
    CHECK(rel(L, Lref) < 1e-13);
    for (Index j = 1; j < n; ++j)  // the strict upper triangle is neither read nor written
      for (Index i = 0; i < j; ++i) CHECK(big(i, j) == -3.0);
    CHECK((big.bottomRows(5).array() == 7.0).all());
    CHECK((big.rightCols(3).array() == 7.0).all());

    // L⁻¹, out of place (upper triangle of X zeroed) and in place on a strided block.
    const MatrixXd Xref = Lref.triangularView<Eigen::Lower>().solve(MatrixXd::Identity(n, n));
    MatrixXd X = MatrixXd::Constant(n, n, 5.0);
    bayesid::dense::lower_inverse(big.topLeftCorner(n, n), X);
    CHECK(rel(X, Xref) < 1e-12);
    CHECK((X.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().array() == 0.0).all());
    MatrixXd big2 = big;
    bayesid::dense::lower_inverse_in_place(big2.topLeftCorner(n, n));
    CHECK(rel(big2.topLeftCorner(n, n), Xref) < 1e-12);
    CHECK((big2.bottomRows(5).array() == 7.0).all());

    // (LLᵀ)⁻¹B and L⁻¹B for 1, 2 (Eigen's vector path) and 5 columns (BLAS).
    for (Index k : {1, 2, 5}) {
      CAPTURE(k);
      const MatrixXd B = MatrixXd::Random(n, k);
      MatrixXd S = B, T = B;
      bayesid::dense::cholesky_solve(L, S);
      bayesid::dense::lower_solve(L, T);
      CHECK(rel(S, A.llt().solve(B)) < 1e-12);
      CHECK(rel(T, Lref.triangularView<Eigen::Lower>().solve(B)) < 1e-12);
    }
    Eigen::VectorXd v = Eigen::VectorXd::Random(n), w = v;
    bayesid::dense::cholesky_solve(L, w);  // a vector binds as one column
    CHECK(rel(w, A.llt().solve(v)) < 1e-12);

    // LᵀL (whole, symmetric): M⁻¹ = L⁻ᵀL⁻¹ from X.
    MatrixXd Z(n, n);
    bayesid::dense::lower_gram(X, Z);
    CHECK(rel(Z, MatrixXd(Xref.transpose() * Xref)) < 1e-12);
    CHECK(rel(Z, MatrixXd(A.inverse())) < 1e-10);
    CHECK((Z - Z.transpose()).cwiseAbs().maxCoeff() == 0.0);
  }
}

TEST_CASE("dense: a matrix that is not positive definite, holds a NaN or is not square is refused") {
  std::mt19937_64 rng(3);
  MatrixXd A = spd(20, rng);
  MatrixXd B = A;
  B(7, 7) = -1.0;
  CHECK_FALSE(bayesid::dense::cholesky_lower(B));
  B = A;
  B(12, 4) = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(bayesid::dense::cholesky_lower(B));
  B = A;
  B(3, 3) = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(bayesid::dense::cholesky_lower(B));
  B = A;
  B(15, 2) = std::numeric_limits<double>::infinity();
  CHECK_FALSE(bayesid::dense::cholesky_lower(B));
  B = A;
  B(2, 15) = std::numeric_limits<double>::quiet_NaN();  // the upper triangle is not read
  CHECK(bayesid::dense::cholesky_lower(B));
  MatrixXd rect(4, 3);
  rect.setIdentity();
  CHECK_FALSE(bayesid::dense::cholesky_lower(rect));
  MatrixXd singular = MatrixXd::Ones(6, 6);  // rank one
  CHECK_FALSE(bayesid::dense::cholesky_lower(singular));
  MatrixXd empty(0, 0);
  CHECK(bayesid::dense::cholesky_lower(empty));
  CHECK(bayesid::dense::backend().find("OpenBLAS") != std::string::npos);
}

TEST_CASE("dense: four threads calling every kernel at once get the bits of the calls one after another") {
  // Debian's sequential OpenBLAS shares its level-3 work buffers between threads without a
  // lock: concurrent dsyrk/dpotrf/dgemm gave other bits in 8–60 of 80 such trials, which is
  // what `enter()` in framework/src/dense.cpp serialises (a threaded build locks them itself).
  const auto work = [](std::uint64_t seed, Index n) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g;
    MatrixXd A(300, n), B(300, n);
    for (Index j = 0; j < n; ++j)
      for (Index i = 0; i < 300; ++i) {
        A(i, j) = g(rng);
        B(i, j) = g(rng);
      }
    MatrixXd acc = MatrixXd::Zero(n, n), C(n, n), D(n, n), X(n, n);
    for (int r = 0; r < 40; ++r) {
      bayesid::dense::gram_lower(A, C);
      bayesid::dense::symmetric_cross_lower(A, B, D);
      bayesid::dense::symmetrize_lower(C);
      C.diagonal().array() += static_cast<double>(n);
      if (!bayesid::dense::cholesky_lower(C)) return MatrixXd(MatrixXd::Constant(n, n, std::nan("")));
      bayesid::dense::lower_inverse(C, X);
      bayesid::dense::lower_gram(X, D);
      bayesid::dense::cross_product(A, B, X);
      bayesid::dense::cholesky_solve(C, X);
      acc += D + X;
    }
    return acc;
  };
  CAPTURE(bayesid::dense::backend());
  for (Index n : {30, 120}) {
    CAPTURE(n);
    std::vector<MatrixXd> sequential, parallel(4);
    for (std::uint64_t i = 0; i < 4; ++i) sequential.push_back(work(i, n));
    for (const MatrixXd& m : sequential) REQUIRE(m.allFinite());
    int differ = 0;
    for (int trial = 0; trial < 10; ++trial) {
      std::vector<std::thread> threads;
      for (std::uint64_t i = 0; i < 4; ++i) threads.emplace_back([&, i] { parallel[i] = work(i, n); });
      for (auto& t : threads) t.join();
      for (std::size_t i = 0; i < 4; ++i)
        differ += std::memcmp(sequential[i].data(), parallel[i].data(), sizeof(double) * static_cast<std::size_t>(n * n)) != 0;
    }
    CHECK(differ == 0);
  }
}
