// Vectorised cos/sin through glibc's libmvec (trig.hpp). The symbols follow the x86-64
// vector function ABI: _ZGVdN4v_cos is cos on 4 doubles in a ymm register (AVX2 'd'),
// _ZGVbN2v_cos on 2 in an xmm register (SSE2 'b'); both are IFUNCs that glibc resolves to
// its best implementation for the CPU.
#include "trig.hpp"

#include <cmath>

#if defined(BAYESID_HAVE_LIBMVEC) && defined(__x86_64__)
#include <immintrin.h>
extern "C" {
__m256d _ZGVdN4v_cos(__m256d);
__m256d _ZGVdN4v_sin(__m256d);
__m128d _ZGVbN2v_cos(__m128d);
__m128d _ZGVbN2v_sin(__m128d);
}
#define BAYESID_TRIG_VECTOR 1
#endif

namespace bayesid::rff {

namespace {

#ifdef BAYESID_TRIG_VECTOR
// One vector of angles, divided by τ and the results scaled (division, not a multiplication by
// 1/τ: the same quotient as the scalar code had).
__attribute__((target("avx2,fma"))) void block_avx2(const double* a, double tau, double scale, double* c, double* s) {
  const __m256d x = _mm256_div_pd(_mm256_loadu_pd(a), _mm256_set1_pd(tau));
  const __m256d k = _mm256_set1_pd(scale);
  _mm256_storeu_pd(c, _mm256_mul_pd(k, _ZGVdN4v_cos(x)));
  _mm256_storeu_pd(s, _mm256_mul_pd(k, _ZGVdN4v_sin(x)));
}
void block_sse2(const double* a, double tau, double scale, double* c, double* s) {
  const __m128d x = _mm_div_pd(_mm_loadu_pd(a), _mm_set1_pd(tau));
  const __m128d k = _mm_set1_pd(scale);
  _mm_storeu_pd(c, _mm_mul_pd(k, _ZGVbN2v_cos(x)));
  _mm_storeu_pd(s, _mm_mul_pd(k, _ZGVbN2v_sin(x)));
}

template <std::size_t width, void (*block)(const double*, double, double, double*, double*)>
void run(const double* a, std::size_t n, double tau, double scale, double* c, double* s) {
  std::size_t i = 0;
  for (; i + width <= n; i += width) block(a + i, tau, scale, c + i, s + i);
  if (i == n) return;
  // The tail, padded with zeros into one more vector (the same kernel for every angle).
  double pa[width] = {}, pc[width], ps[width];
  for (std::size_t j = i; j < n; ++j) pa[j - i] = a[j];
  block(pa, tau, scale, pc, ps);
  for (std::size_t j = i; j < n; ++j) {
    c[j] = pc[j - i];
    s[j] = ps[j - i];
  }
}

bool has_avx2() noexcept {
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
}
#endif

}  // namespace

void scaled_cos_sin(const double* angle, std::size_t n, double tau, double scale, double* cos_out, double* sin_out) {
#ifdef BAYESID_TRIG_VECTOR
  if (has_avx2()) return run<4, block_avx2>(angle, n, tau, scale, cos_out, sin_out);
  return run<2, block_sse2>(angle, n, tau, scale, cos_out, sin_out);
#else
  for (std::size_t i = 0; i < n; ++i) {
    const double x = angle[i] / tau;
    cos_out[i] = scale * std::cos(x);
    sin_out[i] = scale * std::sin(x);
  }
#endif
}

const char* trig_kernel() noexcept {
#ifdef BAYESID_TRIG_VECTOR
  return has_avx2() ? "avx2" : "sse2";
#else
  return "scalar";
#endif
}

}  // namespace bayesid::rff
