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
  const __m256d one = _mm256_set1_pd(1.0);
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
    const __m256d t = _mm256_sub_pd(v, _mm256_cvtepi32_pd(fa)), s = _mm256_sub_pd(one, t);
    const __m256d ss = _mm256_mul_pd(s, s);
    _mm256_store_pd(u0_ + c, _mm256_mul_pd(ss, s));
    _mm256_store_pd(u1_ + c, _mm256_mul_pd(ss, t));
    _mm256_store_pd(u2_ + c, _mm256_mul_pd(_mm256_mul_pd(s, t), t));
    _mm256_store_pd(u3_ + c, _mm256_mul_pd(_mm256_mul_pd(t, t), t));
    _mm256_store_pd(ibar_ + c, _mm256_add_pd(_mm256_cvtepi32_pd(fa), t));
    const __m128i fbv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(fb + c));
    const __m128i fafb = _mm_add_epi32(_mm_mullo_epi32(fa, nbv), fbv);  // fa nb + fb
    _mm_store_si128(reinterpret_cast<__m128i*>(pair_ + c), _mm_add_epi32(_mm_slli_epi32(fafb, 4), copy));
  }
  out_of_range_ |= static_cast<std::uint64_t>(!_mm256_testz_si256(bad, bad));
  return c;
}

}  // namespace
}  // namespace mivs

#endif
