// Cosines and sines of many angles at once, for the random features (features.hpp): the
// trigonometry was an eighth of `ml`'s time on NP at d = 200 (glibc's scalar sincos, about
// 25 ns an angle). glibc's vector math library (libmvec, part of libc6 since 2.22) evaluates
// 4 angles per call with AVX2 and FMA, or 2 with SSE2, in a few nanoseconds an angle, within
// 4 ulp (glibc's documented bound; measured here ≤ 1 ulp of sin and cos).
//
// Every angle of an array goes through the same kernel, the last few padded into one
// vector: the same angle gives the same bits wherever it occurs in Φ (the batch rows, one
// streamed row, a prediction). The kernel is chosen once per process from the CPU (AVX2+FMA,
// else SSE2); without libmvec (another C library or architecture) it is the scalar sincos.
#pragma once

#include <cstddef>

namespace bayesid::rff {

/// cos_out[i] = scale·cos(angle[i] / tau), sin_out[i] = scale·sin(angle[i] / tau), i < n.
void scaled_cos_sin(const double* angle, std::size_t n, double tau, double scale, double* cos_out, double* sin_out);

/// Which kernel scaled_cos_sin uses here: "avx2", "sse2" or "scalar".
[[nodiscard]] const char* trig_kernel() noexcept;

}  // namespace bayesid::rff
