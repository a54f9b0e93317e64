// The AVX-512 members of HistogramPass: the pixels in the reference's grouped order.
// Internal to the kernel: included by mi/histogram_pass.hpp only, after the class.
#pragma once

#if defined(__AVX512F__) && defined(__AVX512DQ__)
#include <immintrin.h>

#include <algorithm>
#include <cmath>

namespace mivs {
namespace {

struct HistogramPass::ScaledLoad {
  ScaledLoad(Scalar scale, int nb)
      : sc(_mm512_set1_pd(scale)),
        top(_mm512_set1_pd(nb)),
        top_bits(_mm512_castpd_si512(_mm512_set1_pd(kMaxIntensity))),
        minus_zero(_mm512_castpd_si512(_mm512_set1_pd(-0.0))) {}
  /// The lanes of k only (the others load zero, in range).
  MIVS_ALWAYS_INLINE __m512d operator()(const Scalar* p, __mmask8& bad, __mmask8 k = 0xff) const {
    const __m512d raw = _mm512_maskz_loadu_pd(k, p);
    const __m512i bits = _mm512_castpd_si512(raw);
    bad |= _mm512_mask_cmpneq_epu64_mask(_mm512_cmpgt_epu64_mask(bits, top_bits), bits, minus_zero);
    return _mm512_min_pd(_mm512_max_pd(_mm512_mul_pd(raw, sc), _mm512_setzero_pd()), top);
  }
  __m512d sc, top;
  __m512i top_bits, minus_zero;
};

inline void HistogramPass::scatter(const Scalar* values, int count, const int* place, Scalar* grouped) {
  const ScaledLoad load(scale_, hist_.n_bins);
  __mmask8 bad = 0;
  int c = 0;
  for (; c + 8 <= count; c += 8) {
    _mm512_i32scatter_pd(grouped, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(place + c)),
                         load(values + c, bad), 8);
  }
  if (c < count) {  // the last vector masked
    const auto k = static_cast<__mmask8>((1u << (count - c)) - 1);
    _mm512_mask_i32scatter_pd(grouped, k, _mm256_maskz_loadu_epi32(k, place + c), load(values + c, bad, k), 8);
  }
  out_of_range_ |= bad;
}

inline void HistogramPass::add_group(const Scalar* x, const Scalar* ts, int count, int fb) {
  const int nb = hist_.n_bins;
  touched_windows_ = 0;
  int win = std::min(fb, nb - 2);  // bins win and win + 1: at first the reference's own and the next
  for (int b0 = 0; b0 < count; b0 += kGroupChunk) {
    const int m = std::min(kGroupChunk, count - b0);
    int counts[kMaxGroupBins] = {};  // the chunk's pixels by bin
    const int queued = add_window<true>(x + b0, ts + b0, m, win, queue_x_, queue_t_, counts);
    const int next = best_window(counts, nb);  // the next chunk's: the two neighbouring bins with the most
    if (queued > 0) {
      counts[win] = counts[win + 1] = 0;  // the queue's
      const int left = add_window<false>(queue_x_, queue_t_, queued, best_window(counts, nb), left_x_, left_t_, nullptr);
      for (int c0 = 0; c0 < left; c0 += kChunk) add_queue(left_x_ + c0, left_t_ + c0, std::min(kChunk, left - c0), fb);
    }
    win = next;
  }
  const Eigen::Matrix<Scalar, 5, 5>& wx = window_weights();
  const Eigen::Matrix<Scalar, 4, 4> wr = parzen_from_bernstein3() * bernstein3_from_power();  // phi(t*) from powers
  for (int b = 0; b + 1 < nb; ++b) {  // the window sums into bins b - 1 .. b + 3 (rows b .. b + 4)
    if ((touched_windows_ >> b & 1u) == 0) continue;
    const Scalar* cell = window_cells_ + b * kWindowSums * kLanes;
    Eigen::Matrix<Scalar, 5, 4> sums;  // sum x'^i t*^j (i < 4), then sum (x' - 1)+^3 t*^j
    for (int j = 0; j < kWindowSums; ++j) sums(j / 4, j % 4) = j == 0 ? window_hits_[b] : sum_lanes(cell + j * kLanes);
    // A bin is a sum of non-negative terms: below zero it is rounding alone (the signed
    // terms of the power forms cancel, e.g. for a bin that only pixels just below an edge
    // touch), and left there it could make a marginal negative under a positive bin, the
    // MI's log of a negative ratio (NaN, seen for intensities within 1e-9 of a bin edge).
    // Clamped, every bin and marginal stays >= 0. A bin that no pixel touches can come out
    // as a rounding-level positive value instead of zero (up to 1.3e-15 of the total seen,
    // for constant, binary and ramp images): the cubic of bin b continued and the jump
    // term cancel for the pixels of bin b + 1.
    const Eigen::Matrix<Scalar, 5, 4> bins = (wx * sums * wr.transpose()).cwiseMax(0.0);
    for (int i = 0; i < 5; ++i) {
      for (int j = 0; j < 4; ++j) hist_.joint[hist_.bin_index(b + i, fb + j)] += bins(i, j);
    }
  }
}

inline int HistogramPass::prologue_avx512(const Scalar* values, int m, const int* fb, Scalar* grouped, const int* place) {
  const ScaledLoad load(scale_, hist_.n_bins);
  __mmask8 bad = 0;
  int c = 0;
  for (; c + 8 <= m; c += 8) {
    const __m512d v = load(values + c, bad);
    if (grouped != nullptr) {  // v = fa + t exactly
      _mm512_i32scatter_pd(grouped, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(place + c)), v, 8);
    }
    store_weights(c, v, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(fb + c)));
  }
  out_of_range_ |= bad;
  return c;
}

MIVS_ALWAYS_INLINE inline void HistogramPass::store_weights(int c, __m512d v, __m256i fb) {
  static_assert(kCopies == 4 && kChunk % 8 == 0, "the copy pattern repeats every 8 pixels");
  const int nb = hist_.n_bins;
  const __m256i fa = _mm256_min_epi32(_mm512_cvttpd_epi32(v), _mm256_set1_epi32(nb - 1));
  const __m512d t = _mm512_sub_pd(v, _mm512_cvtepi32_pd(fa)), s = _mm512_sub_pd(_mm512_set1_pd(1.0), t);
  const __m512d ss = _mm512_mul_pd(s, s);
  _mm512_store_pd(u0_ + c, _mm512_mul_pd(ss, s));
  _mm512_store_pd(u1_ + c, _mm512_mul_pd(ss, t));
  _mm512_store_pd(u2_ + c, _mm512_mul_pd(_mm512_mul_pd(s, t), t));
  _mm512_store_pd(u3_ + c, _mm512_mul_pd(_mm512_mul_pd(t, t), t));
  const __m256i copy = _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 0, 1, 2, 3),
                                          _mm256_set1_epi32(static_cast<int>(copy_stride_)));
  const __m256i fafb = _mm256_add_epi32(_mm256_mullo_epi32(fa, _mm256_set1_epi32(nb)), fb);  // fa nb + fb
  _mm256_store_si256(reinterpret_cast<__m256i*>(pair_ + c), _mm256_add_epi32(_mm256_slli_epi32(fafb, 4), copy));
}

inline const Eigen::Matrix<Scalar, 5, 5>& HistogramPass::window_weights() {
  static const Eigen::Matrix<Scalar, 5, 5> w = [] {
    Eigen::Matrix<Scalar, 5, 5> m = Eigen::Matrix<Scalar, 5, 5>::Zero();
    m.topLeftCorner<4, 4>() = parzen_from_bernstein3() * bernstein3_from_power();
    m.col(4) << 1.0 / 6.0, -4.0 / 6.0, 1.0, -4.0 / 6.0, 1.0 / 6.0;
    return m;
  }();
  return w;
}

inline int HistogramPass::best_window(const int* counts, int nb) {
  int best = 0;
  for (int b = 1; b + 1 < nb; ++b) {
    if (counts[b] + counts[b + 1] > counts[best] + counts[best + 1]) best = b;
  }
  return best;
}

template <bool kCount>
inline int HistogramPass::add_window(const Scalar* x, const Scalar* ts, int m, int b, Scalar* qx, Scalar* qt, int* counts) {
  const int nb = hist_.n_bins;
  const __m512d base = _mm512_set1_pd(b), zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0);
  const __m512d top = _mm512_set1_pd(b + 2 == nb ? std::nextafter(2.0, 3.0) : 2.0);
  const __m512i last = _mm512_set1_epi64(nb - 1), one64 = _mm512_set1_epi64(1);
  __m512d acc[kWindowSums];
  for (__m512d& a : acc) a = _mm512_setzero_pd();
  __m512i bytes = _mm512_setzero_si512();  // byte a of a lane: its pixels in bin a
  int queued = 0;
  auto add = [&](const __m512d v, const __m512d r, const __mmask8 valid) MIVS_ALWAYS_INLINE {
    const __m512d t = _mm512_sub_pd(v, base);  // exact, as Ibar - first is
    const __mmask8 in =
        _mm512_mask_cmp_pd_mask(_mm512_mask_cmp_pd_mask(valid, t, zero, _CMP_GE_OQ), t, top, _CMP_LT_OQ);
    const __mmask8 miss = valid & static_cast<__mmask8>(~in);
    _mm512_storeu_pd(qx + queued, _mm512_maskz_compress_pd(miss, v));
    _mm512_storeu_pd(qt + queued, _mm512_maskz_compress_pd(miss, r));
    queued += _mm_popcnt_u32(miss);
    if (kCount) {
      const __m512i fa = _mm512_min_epi64(_mm512_cvttpd_epi64(v), last);
      bytes = _mm512_mask_add_epi64(bytes, valid, bytes, _mm512_sllv_epi64(one64, _mm512_slli_epi64(fa, 3)));
    }
    const __m512d tp[4] = {one, t, _mm512_mul_pd(t, t), _mm512_mul_pd(_mm512_mul_pd(t, t), t)};
    const __m512d rp[4] = {one, r, _mm512_mul_pd(r, r), _mm512_mul_pd(_mm512_mul_pd(r, r), r)};
    const __m512d u = _mm512_max_pd(_mm512_sub_pd(t, one), zero), u3 = _mm512_mul_pd(_mm512_mul_pd(u, u), u);
    for (int j = 1; j < 4; ++j) acc[j] = _mm512_mask_add_pd(acc[j], in, acc[j], rp[j]);
    for (int i = 1; i < 4; ++i) {
      acc[4 * i] = _mm512_mask_add_pd(acc[4 * i], in, acc[4 * i], tp[i]);
      for (int j = 1; j < 4; ++j) acc[4 * i + j] = _mm512_mask3_fmadd_pd(tp[i], rp[j], acc[4 * i + j], in);
    }
    acc[16] = _mm512_mask_add_pd(acc[16], in, acc[16], u3);
    for (int j = 1; j < 4; ++j) acc[16 + j] = _mm512_mask3_fmadd_pd(u3, rp[j], acc[16 + j], in);
  };
  int q = 0;
  for (; q + 8 <= m; q += 8) add(_mm512_loadu_pd(x + q), _mm512_loadu_pd(ts + q), 0xff);
  if (q < m) {
    const auto valid = static_cast<__mmask8>((1u << (m - q)) - 1);
    add(_mm512_maskz_loadu_pd(valid, x + q), _mm512_maskz_loadu_pd(valid, ts + q), valid);
  }
  Scalar* cell = window_cells_ + b * kWindowSums * kLanes;
  if ((touched_windows_ >> b & 1u) == 0) {
    for (int j = 1; j < kWindowSums; ++j) _mm512_store_pd(cell + j * kLanes, acc[j]);
    window_hits_[b] = m - queued;
    touched_windows_ |= 1u << b;
  } else {
    for (int j = 1; j < kWindowSums; ++j) {
      _mm512_store_pd(cell + j * kLanes, _mm512_add_pd(acc[j], _mm512_load_pd(cell + j * kLanes)));
    }
    window_hits_[b] += m - queued;
  }
  if (kCount) {  // byte a of the lanes summed as 16-bit integers: as bytes they could carry
    const __m512i wide = _mm512_add_epi16(_mm512_cvtepu8_epi16(_mm512_castsi512_si256(bytes)),
                                          _mm512_cvtepu8_epi16(_mm512_extracti64x4_epi64(bytes, 1)));
    const __m256i half = _mm256_add_epi16(_mm512_castsi512_si256(wide), _mm512_extracti64x4_epi64(wide, 1));
    const __m128i sum = _mm_add_epi16(_mm256_castsi256_si128(half), _mm256_extracti128_si256(half, 1));
    auto* out = reinterpret_cast<__m256i*>(counts);
    _mm256_storeu_si256(out, _mm256_add_epi32(_mm256_loadu_si256(out), _mm256_cvtepu16_epi32(sum)));
  }
  return queued;
}

inline void HistogramPass::add_queue(const Scalar* qx, const Scalar* qt, int count, int fb) {
  const __m256i f = _mm256_set1_epi32(fb);
  for (int c = 0; c < count; c += 8) {  // the last vector's lanes past count: zeros, never summed
    const auto valid = static_cast<__mmask8>(count - c >= 8 ? 0xff : (1u << (count - c)) - 1);
    store_weights(c, _mm512_maskz_loadu_pd(valid, qx + c), f);
  }
  add_moments(count, qt);
}

}  // namespace
}  // namespace mivs

#endif
