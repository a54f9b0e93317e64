// What the kernel's SIMD loops share: inlining attributes and the lane sums.
// Internal to the kernel (cpp/src): not part of the public headers.
#pragma once

#include "mivs/types.hpp"

/// For the small lambdas of the SIMD loops, which must be inlined to vectorise.
#if defined(__GNUC__) || defined(__clang__)
#define MIVS_ALWAYS_INLINE __attribute__((always_inline))
#else
#define MIVS_ALWAYS_INLINE
#endif

/// For the per-pixel loops written with Eigen's small fixed-size expressions:
/// inlines every call in the function, so that a change elsewhere in the file
/// cannot tip the compiler's inlining budget into one call per Eigen operator
/// and pixel (seen once: unrolling other loops of the file made the full
/// Hessian several times slower that way).
#if defined(__GNUC__) && !defined(__clang__)
#define MIVS_FLATTEN __attribute__((flatten))
#else
#define MIVS_FLATTEN
#endif

namespace mivs {

/// Lanes of the partial sums the SIMD loops keep (SIMD across pixels).
inline constexpr int kLanes = 8;

/// The sum of kLanes partial sums, in a fixed order: results depend on the input only.
inline Scalar sum_lanes(const Scalar* v) {
  return ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]));
}

}  // namespace mivs
