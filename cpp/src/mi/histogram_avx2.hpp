// The AVX2 members of HistogramPass (the AVX-512 ones: histogram_grouped.hpp).
// Internal to the kernel: included by mi/histogram_pass.hpp only, after the class.
#pragma once

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
#include <immintrin.h>

#include <cstdint>

namespace mivs {
namespace {

inline int HistogramPass::prologue_avx2(const Scalar* values, int m, const int* fb) {
  const int nb = hist_.n_bins;
  const __m256d sc = _mm256_set1_pd(scale_), top = _mm256_set1_pd(nb), zero = _mm256_setzero_pd();
  const __m128i last = _mm_set1_epi32(nb - 1), nbv = _mm_set1_epi32(nb);
  const __m128i copy = _mm_mullo_epi32(_mm_setr_epi32(0, 1, 2, 3), _mm_set1_epi32(static_cast<int>(copy_stride_)));
  // out_of_range as signed compares: the bits above 255's, -0.0 excepted, with the sign bit flipped
  const __m256i flip = _mm256_set1_epi64x(static_cast<long long>(0x8000000000000000ULL));
  const __m256i top_bits = _mm256_xor_si256(_mm256_castpd_si256(_mm256_set1_pd(kMaxIntensity)), flip);
  const __m256i minus_zero = _mm256_castpd_si256(_mm256_set1_pd(-0.0));
  __m256i bad = _mm256_setzero_si256();
  int c = 0;
  static_assert(kCopies == 4 && kChunk % 4 == 0, "the copy pattern repeats every 4 pixels");
  for (; c + 4 <= m; c += 4) {
    const __m256d raw = _mm256_loadu_pd(values + c);
    const __m256i bits = _mm256_castpd_si256(raw);
    bad = _mm256_or_si256(bad, _mm256_andnot_si256(_mm256_cmpeq_epi64(bits, minus_zero),
                                                   _mm256_cmpgt_epi64(_mm256_xor_si256(bits, flip), top_bits)));
    // bin_position: max(0, NaN) is 0, as std::max(0, NaN) there
    const __m256d v = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(raw, sc), zero), top);
    const __m128i fa = _mm_min_epi32(_mm256_cvttpd_epi32(v), last);
    _mm256_storeu_pd(t_ + c, _mm256_sub_pd(v, _mm256_cvtepi32_pd(fa)));  // add_moments forms the weights
    const __m128i fbv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(fb + c));
    const __m128i fafb = _mm_add_epi32(_mm_mullo_epi32(fa, nbv), fbv);  // fa nb + fb
    _mm_storeu_si128(reinterpret_cast<__m128i*>(pair_ + c), _mm_add_epi32(_mm_slli_epi32(fafb, 4), copy));
  }
  out_of_range_ |= static_cast<std::uint64_t>(!_mm256_testz_si256(bad, bad));
  return c;
}

/// Adds u u*^T to a pair's 16 sums as four rows: row r, lane k holds the product of u[k ^ 2 (r / 2)]
/// and u*[k ^ (r % 2)] (to_row_major() puts them in place); two swaps, no broadcast per weight.
MIVS_ALWAYS_INLINE inline void add_products(Scalar* sums, __m256d u, __m256d w) {
  const __m256d u2 = _mm256_permute2f128_pd(u, u, 0x01), w1 = _mm256_permute_pd(w, 0b0101);
  _mm256_store_pd(sums, _mm256_fmadd_pd(u, w, _mm256_load_pd(sums)));
  _mm256_store_pd(sums + 4, _mm256_fmadd_pd(u, w1, _mm256_load_pd(sums + 4)));
  _mm256_store_pd(sums + 8, _mm256_fmadd_pd(u2, w, _mm256_load_pd(sums + 8)));
  _mm256_store_pd(sums + 12, _mm256_fmadd_pd(u2, w1, _mm256_load_pd(sums + 12)));
}

inline void HistogramPass::add_moments_avx2(int m, const Scalar* tb) {
  Scalar* base = partial_;
  // Both pixels' weights formed in registers from t and t* (u* rounded as bernstein3 rounds
  // it; u's third weight as (s t) t, where bernstein3 has s (t t)): four pixels at a time as
  // vectors over the pixels, then transposed (fewer operations than forming each pixel's
  // from broadcasts and blends), the pixels left one by one. No weight goes through memory.
  const __m256d one = _mm256_set1_pd(1.0);
  int c = 0;
  for (; c + 4 <= m; c += 4) {
    const __m256d t = _mm256_loadu_pd(t_ + c), s = _mm256_sub_pd(one, t);
    const __m256d ss = _mm256_mul_pd(s, s), st = _mm256_mul_pd(s, t), tt = _mm256_mul_pd(t, t);
    __m256d u[4] = {_mm256_mul_pd(ss, s), _mm256_mul_pd(ss, t), _mm256_mul_pd(st, t), _mm256_mul_pd(tt, t)};
    const __m256d tr = _mm256_loadu_pd(tb + c), sr = _mm256_sub_pd(one, tr);
    const __m256d srsr = _mm256_mul_pd(sr, sr), trtr = _mm256_mul_pd(tr, tr);
    __m256d w[4] = {_mm256_mul_pd(srsr, sr), _mm256_mul_pd(srsr, tr), _mm256_mul_pd(trtr, sr),
                    _mm256_mul_pd(trtr, tr)};
    transpose4(u);
    transpose4(w);
    for (int q = 0; q < 4; ++q) add_products(base + pair_[c + q], u[q], w[q]);
  }
  for (; c < m; ++c) {
    const __m256d t = _mm256_broadcast_sd(t_ + c), s = _mm256_sub_pd(one, t);
    // (s s s, s s t, s t t, t t t): (s, s, s, t) (s, s, t, t), then times (s, t, t, t)
    const __m256d u = _mm256_mul_pd(_mm256_mul_pd(_mm256_blend_pd(s, t, 0b1000), _mm256_blend_pd(s, t, 0b1100)),
                                    _mm256_blend_pd(s, t, 0b1110));
    const __m256d tr = _mm256_broadcast_sd(tb + c), sr = _mm256_sub_pd(one, tr);
    const __m256d a = _mm256_blend_pd(sr, tr, 0b1100), b = _mm256_blend_pd(sr, tr, 0b1010);
    add_products(base + pair_[c], u, _mm256_mul_pd(_mm256_mul_pd(a, a), b));
  }
}

void HistogramPass::to_row_major() {  // not inline: see its declaration
  for (std::size_t p = 0; p < size_; p += 16) {
    Scalar sums[16];
    for (int r = 0; r < 4; ++r) {
      for (int k = 0; k < 4; ++k) sums[4 * (k ^ (r & 2)) + (k ^ (r & 1))] = partial_[p + 4 * r + k];
    }
    std::copy(sums, sums + 16, partial_ + p);
  }
}

}  // namespace
}  // namespace mivs

#endif
