// Helpers shared by the passes of the MI kernel: bins check, 6x6 sums, chunks, scratch.
// Internal to the kernel: included by cpp/src/mutual_information.cpp only.
#pragma once

#if defined(__AVX2__)
#include <immintrin.h>
#endif
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "../simd.hpp"
#include "mivs/bspline.hpp"
#include "mivs/types.hpp"

namespace mivs {
namespace {

void check_bins(int n_bins) {
  if (n_bins < kMinBins || n_bins > kMaxBins) {
    throw std::invalid_argument("bins: expected an integer in [" + std::to_string(kMinBins) + ", " +
                                std::to_string(kMaxBins) + "], got " + std::to_string(n_bins));
  }
}

/// Adds c * u^T u to the upper triangle of h.
template <class Vec>
inline void add_outer_upper(Matrix6& h, Scalar c, const Vec& u) {
  for (int a = 0; a < 6; ++a) {
    const Scalar ca = c * u[a];
    for (int b = a; b < 6; ++b) h(a, b) += ca * u[b];
  }
}

inline void symmetrise_from_upper(Matrix6& h) {
  h.triangularView<Eigen::StrictlyLower>() = h.transpose();
}

using ConstArray4 = Eigen::Map<const Weights4, Eigen::Unaligned>;

/// Histograms up to this many bins are built from per-pair moments (below);
/// larger ones bin every pixel directly.
constexpr int kMaxPairBins = 32;

constexpr int kChunk = 64;  ///< pixels per chunk of the SIMD passes (a multiple of kLanes)

/// The first 64-byte aligned address from p on (buffers allocated 8 values longer).
inline Scalar* align64(Scalar* p) {
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  return p + ((64 - a % 64) % 64) / sizeof(Scalar);
}

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
/// v[k][l] <- v[l][k]: four vectors of 4 doubles transposed, for the AVX2 histogram and scores
/// passes. bernstein3_interleaved, which AVX-512 builds run too, stores its own as it forms it.
MIVS_ALWAYS_INLINE inline void transpose4(__m256d* v) {
  const __m256d a = _mm256_unpacklo_pd(v[0], v[1]), b = _mm256_unpackhi_pd(v[0], v[1]);
  const __m256d c = _mm256_unpacklo_pd(v[2], v[3]), d = _mm256_unpackhi_pd(v[2], v[3]);
  v[0] = _mm256_permute2f128_pd(a, c, 0x20);
  v[1] = _mm256_permute2f128_pd(b, d, 0x20);
  v[2] = _mm256_permute2f128_pd(a, c, 0x31);
  v[3] = _mm256_permute2f128_pd(b, d, 0x31);
}
#endif

/// out[4 c .. 4 c + 3] = bernstein3(t[c]) for c < m (m <= kChunk; out holds 4 kChunk):
/// the reference's Bernstein weights, formed as the passes go from 8 bytes per
/// pixel rather than read as 32 (which would not stay in cache).
inline void bernstein3_interleaved(const Scalar* t, int m, Scalar* out) {
  int c = 0;
#if defined(__AVX2__)
  const __m256d one = _mm256_set1_pd(1.0);
  for (; c + 4 <= m; c += 4) {
    const __m256d tv = _mm256_loadu_pd(t + c), sv = _mm256_sub_pd(one, tv);
    const __m256d s2 = _mm256_mul_pd(sv, sv), t2 = _mm256_mul_pd(tv, tv);
    const __m256d v0 = _mm256_mul_pd(s2, sv), v1 = _mm256_mul_pd(s2, tv);
    const __m256d v2 = _mm256_mul_pd(sv, t2), v3 = _mm256_mul_pd(t2, tv);
    // 4x4 transpose: pixel c + i gets (v0, v1, v2, v3)[i]
    const __m256d a = _mm256_unpacklo_pd(v0, v1), b = _mm256_unpackhi_pd(v0, v1);
    const __m256d d = _mm256_unpacklo_pd(v2, v3), e = _mm256_unpackhi_pd(v2, v3);
    _mm256_store_pd(out + 4 * c, _mm256_permute2f128_pd(a, d, 0x20));
    _mm256_store_pd(out + 4 * c + 4, _mm256_permute2f128_pd(b, e, 0x20));
    _mm256_store_pd(out + 4 * c + 8, _mm256_permute2f128_pd(a, d, 0x31));
    _mm256_store_pd(out + 4 * c + 12, _mm256_permute2f128_pd(b, e, 0x31));
  }
#endif
  for (; c < m; ++c) Eigen::Map<Weights4>(out + 4 * c) = bernstein3(t[c]);
}

/// At least n values of this thread's scratch space, kept from call to call: fresh
/// buffers of the gradient pass's size (a few hundred KB) would take a page fault
/// per 4 KiB on every call. Each thread has its own, so the kernels stay thread-safe.
Scalar* scratch(std::size_t n) {
  thread_local std::vector<Scalar> buffer;
  if (buffer.size() < n) buffer.resize(n);
  return buffer.data();
}

/// scratch() for n ints (a buffer of its own).
inline int* int_scratch(std::size_t n) {  // inline: only AVX2 builds use it
  thread_local std::vector<int> buffer;
  if (buffer.size() < n) buffer.resize(n);
  return buffer.data();
}

}  // namespace
}  // namespace mivs
