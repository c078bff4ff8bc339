// Dense kernels of the numerical core through LAPACK/BLAS (OpenBLAS): bayesid/dense.hpp.
// The Fortran entry points are declared here rather than through cblas.h, whose folder
// depends on the OpenBLAS flavour (openblas-serial, -pthread, -openmp); OpenBLAS
// implements each of them in C, so no hidden string-length arguments are involved.
#include "bayesid/dense.hpp"

#include <cmath>
#include <cstdlib>
#include <mutex>

extern "C" {
void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
void dtrtri_(const char* uplo, const char* diag, const int* n, double* a, const int* lda, int* info);
void dtrsm_(const char* side, const char* uplo, const char* transa, const char* diag, const int* m, const int* n,
            const double* alpha, const double* a, const int* lda, double* b, const int* ldb);
void dtrmm_(const char* side, const char* uplo, const char* transa, const char* diag, const int* m, const int* n,
            const double* alpha, const double* a, const int* lda, double* b, const int* ldb);
void dsyrk_(const char* uplo, const char* trans, const int* n, const int* k, const double* alpha, const double* a,
            const int* lda, const double* beta, double* c, const int* ldc);
void dsyr2k_(const char* uplo, const char* trans, const int* n, const int* k, const double* alpha, const double* a,
             const int* lda, const double* b, const int* ldb, const double* beta, double* c, const int* ldc);
void dgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k, const double* alpha,
            const double* a, const int* lda, const double* b, const int* ldb, const double* beta, double* c,
            const int* ldc);
void dlauum_(const char* uplo, const int* n, double* a, const int* lda, int* info);
// OpenBLAS's own (every flavour has them).
void openblas_set_num_threads(int threads);
char* openblas_get_config(void);
int openblas_get_parallel(void);  // 0: the sequential build, 1: pthreads, 2: OpenMP
// The pthreads build's: joins its worker threads (started when it loads, one per core but
// one; it starts them again itself should a call ask for more than one thread). Weak: the
// serial and OpenMP flavours have no such function.
__attribute__((weak)) int blas_thread_shutdown_(void);
}

namespace bayesid::dense {

using Eigen::Index;
using Eigen::MatrixXd;

namespace {

// The kernels are called with c ≤ a few hundred, one estimate per thread (study workers,
// hosts): OpenBLAS's own threads would only contend with those. A flavour with threads
// (libopenblas0-pthread, the one cmake/debian-packages.txt installs) is asked for one, unless
// the user chose through OpenBLAS's environment variables.
//
// Concurrent callers. OpenBLAS's sequential build (Debian's libopenblas0-serial 0.3.21) is
// not safe to call from several threads at once: its level-3 routines share work buffers
// without a lock, and four threads calling dsyrk, dpotrf or dgemm concurrently got other
// bits than the same calls one after another in 8 to 60 of 80 trials (a race, not rounding:
// the pthreads build gives the sequential bits every time). With that build every call
// below holds one process-wide lock, so threads are correct and serialised in BLAS; with a
// threaded build (pthreads, OpenMP: the library locks its own buffers) the lock is not taken.
// (Configured when libbayesid is loaded, so that the plugins' own BLAS and LAPACK calls, Ipopt's
// MUMPS and Ceres's, also run on one thread when OpenBLAS provides libblas.so.3.)
bool configure() {
  static std::once_flag once;
  static bool serial = false;
  std::call_once(once, [] {
    serial = openblas_get_parallel() == 0;
    if (!std::getenv("OPENBLAS_NUM_THREADS") && !std::getenv("OMP_NUM_THREADS")) {
      openblas_set_num_threads(1);
      // The workers the pthreads build started at load would otherwise spin (sched_yield)
      // for about 0.1 s of a second core before they sleep: in every process, a CLI
      // call of 40 ms included.
      if (openblas_get_parallel() == 1 && blas_thread_shutdown_ != nullptr) blas_thread_shutdown_();
    }
  });
  return serial;
}
[[maybe_unused]] const bool configured_at_load = configure();

[[nodiscard]] std::unique_lock<std::mutex> enter() {
  static std::mutex lock;
  return configure() ? std::unique_lock<std::mutex>(lock) : std::unique_lock<std::mutex>();
}

// LAPACK's dimensions are int: a c×c matrix with c ≥ 2³¹ would need 32 EiB.
int lapack_int(Index n) { return static_cast<int>(n); }

// L⁻¹ in place for the lower-triangular n×n block at X (leading dimension ld), by
// recursive blocking so that the work is BLAS-3 (n³/3 flops):
// inv([A 0; B C]) = [A⁻¹ 0; −C⁻¹BA⁻¹ C⁻¹]. A and C are inverted first, then B ← −C⁻¹(BA⁻¹)
// by two triangular products; LAPACK's dtrtri at the leaves. Measured at c = 80 with
// OpenBLAS 0.3.21: 9.8 µs, against 15.7 µs with triangular solves in place of the
// products, 25 µs for dtrtri alone (unblocked below 64) and 24 µs for Eigen's.
void inverse_block(double* X, int n, int ld) {
  if (n <= 16) {
    int info = 0;
    dtrtri_("L", "N", &n, X, &ld, &info);  // (info ≠ 0 only for a zero diagonal; never for a Cholesky factor)
    return;
  }
  const int n1 = n / 2, n2 = n - n1;
  const double one = 1.0, minus_one = -1.0;
  double* A = X;
  double* B = X + n1;
  double* C = X + n1 + static_cast<std::ptrdiff_t>(n1) * ld;
  inverse_block(A, n1, ld);
  inverse_block(C, n2, ld);
  dtrmm_("R", "L", "N", "N", &n2, &n1, &one, A, &ld, B, &ld);
  dtrmm_("L", "L", "N", "N", &n2, &n1, &minus_one, C, &ld, B, &ld);
}

}  // namespace

bool cholesky_lower(Eigen::Ref<MatrixXd> A) noexcept {
  const Index n = A.rows();
  if (n != A.cols()) return false;
  if (n == 0) return true;
  const auto guard = enter();
  const int nn = lapack_int(n), ld = lapack_int(A.outerStride());
  int info = 0;
  dpotrf_("L", &nn, A.data(), &ld, &info);
  if (info != 0) return false;
  // OpenBLAS's dpotrf tests a pivot with `≤ 0`, which a NaN passes. A NaN or ±Inf anywhere
  // in row i of the lower triangle reaches L_ii (L_ii² = A_ii − Σ_k L_ik²), so the
  // diagonal tells.
  for (Index i = 0; i < n; ++i)
    if (!(A(i, i) > 0.0) || !std::isfinite(A(i, i))) return false;
  return true;
}

void lower_inverse_in_place(Eigen::Ref<MatrixXd> L) noexcept {
  const Index n = L.rows();
  if (n == 0) return;
  const auto guard = enter();
  L.triangularView<Eigen::StrictlyUpper>().setZero();
  inverse_block(L.data(), lapack_int(n), lapack_int(L.outerStride()));
}

void lower_inverse(const Eigen::Ref<const MatrixXd>& L, Eigen::Ref<MatrixXd> X) noexcept {
  X.triangularView<Eigen::Lower>() = L.triangularView<Eigen::Lower>();
  lower_inverse_in_place(X);
}

namespace {

// B ← L⁻¹B, then (with `back`) B ← L⁻ᵀB: Eigen's vector path for one or two columns (O(n²),
// no packing, no call overhead), dtrsm for more.
void triangular_solves(const Eigen::Ref<const MatrixXd>& L, Eigen::Ref<MatrixXd> B, bool back) noexcept {
  const Index n = L.rows();
  if (n == 0 || B.cols() == 0) return;
  if (B.cols() <= 2) {
    for (Index j = 0; j < B.cols(); ++j) {
      auto b = B.col(j);
      L.triangularView<Eigen::Lower>().solveInPlace(b);
      if (back) L.triangularView<Eigen::Lower>().adjoint().solveInPlace(b);
    }
    return;
  }
  const auto guard = enter();
  const int m = lapack_int(n), k = lapack_int(B.cols()), lda = lapack_int(L.outerStride()),
            ldb = lapack_int(B.outerStride());
  const double one = 1.0;
  dtrsm_("L", "L", "N", "N", &m, &k, &one, L.data(), &lda, B.data(), &ldb);
  if (back) dtrsm_("L", "L", "T", "N", &m, &k, &one, L.data(), &lda, B.data(), &ldb);
}

}  // namespace

void cholesky_solve(const Eigen::Ref<const MatrixXd>& L, Eigen::Ref<MatrixXd> B) noexcept {
  triangular_solves(L, B, true);
}

void lower_solve(const Eigen::Ref<const MatrixXd>& L, Eigen::Ref<MatrixXd> B) noexcept {
  triangular_solves(L, B, false);
}

void lower_gram(const Eigen::Ref<const MatrixXd>& L, Eigen::Ref<MatrixXd> Z) noexcept {
  const Index n = L.rows();
  if (n == 0) return;
  const auto guard = enter();
  Z.triangularView<Eigen::Lower>() = L.triangularView<Eigen::Lower>();
  const int nn = lapack_int(n), ld = lapack_int(Z.outerStride());
  int info = 0;
  dlauum_("L", &nn, Z.data(), &ld, &info);  // the lower triangle of LᵀL
  symmetrize_lower(Z);
}

void gram_lower(const Eigen::Ref<const MatrixXd>& A, Eigen::Ref<MatrixXd> C, double alpha, double beta) noexcept {
  const Index n = A.cols(), k = A.rows();
  if (n == 0) return;
  if (k == 0) {  // an empty sum: C ← βC
    if (beta == 0.0) C.triangularView<Eigen::Lower>().setZero();
    else C.triangularView<Eigen::Lower>() *= beta;
    return;
  }
  const auto guard = enter();
  const int nn = lapack_int(n), kk = lapack_int(k), lda = lapack_int(A.outerStride()), ldc = lapack_int(C.outerStride());
  dsyrk_("L", "T", &nn, &kk, &alpha, A.data(), &lda, &beta, C.data(), &ldc);
}

namespace {
// C ← α op(A)B + β C with op(A) = A (trans "N": m × k) or Aᵀ (trans "T": A is k × m).
void gemm(const char* trans, const Eigen::Ref<const MatrixXd>& A, const Eigen::Ref<const MatrixXd>& B,
          Eigen::Ref<MatrixXd> C, double alpha, double beta) noexcept {
  const bool t = trans[0] == 'T';
  const Index m = t ? A.cols() : A.rows(), n = B.cols(), k = t ? A.rows() : A.cols();
  if (m == 0 || n == 0) return;
  if (k == 0) {
    if (beta == 0.0) C.setZero();
    else C *= beta;
    return;
  }
  const auto guard = enter();
  const int mm = lapack_int(m), nn = lapack_int(n), kk = lapack_int(k), lda = lapack_int(A.outerStride()),
            ldb = lapack_int(B.outerStride()), ldc = lapack_int(C.outerStride());
  dgemm_(trans, "N", &mm, &nn, &kk, &alpha, A.data(), &lda, B.data(), &ldb, &beta, C.data(), &ldc);
}
}  // namespace

void product(const Eigen::Ref<const MatrixXd>& A, const Eigen::Ref<const MatrixXd>& B, Eigen::Ref<MatrixXd> C,
             double alpha, double beta) noexcept {
  gemm("N", A, B, C, alpha, beta);
}

void cross_product(const Eigen::Ref<const MatrixXd>& A, const Eigen::Ref<const MatrixXd>& B, Eigen::Ref<MatrixXd> C,
                   double alpha, double beta) noexcept {
  gemm("T", A, B, C, alpha, beta);
}

void symmetric_cross_lower(const Eigen::Ref<const MatrixXd>& A, const Eigen::Ref<const MatrixXd>& B,
                           Eigen::Ref<MatrixXd> C, double alpha, double beta) noexcept {
  const Index n = A.cols(), k = A.rows();
  if (n == 0) return;
  if (k == 0) {
    if (beta == 0.0) C.triangularView<Eigen::Lower>().setZero();
    else C.triangularView<Eigen::Lower>() *= beta;
    return;
  }
  const auto guard = enter();
  const int nn = lapack_int(n), kk = lapack_int(k), lda = lapack_int(A.outerStride()), ldb = lapack_int(B.outerStride()),
            ldc = lapack_int(C.outerStride());
  dsyr2k_("L", "T", &nn, &kk, &alpha, A.data(), &lda, B.data(), &ldb, &beta, C.data(), &ldc);
}

void symmetrize_lower(Eigen::Ref<MatrixXd> C) noexcept {
  const Index n = C.rows();
  for (Index j = 1; j < n; ++j)  // column by column: C(i, j) = C(j, i), i < j
    for (Index i = 0; i < j; ++i) C(i, j) = C(j, i);
}

std::string backend() {
  const char* config = openblas_get_config();
  std::string out = config ? std::string(config) : std::string("OpenBLAS");
  const int parallel = openblas_get_parallel();
  out += parallel == 0   ? " (sequential build: calls from several threads are serialised)"
         : parallel == 1 ? " (pthreads build, one thread per call)"
                         : " (OpenMP build, one thread per call)";
  return out;
}

}  // namespace bayesid::dense
