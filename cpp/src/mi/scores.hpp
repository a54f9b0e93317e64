// Pass 2: each pixel's score, dMI/dIbar_k, from the histogram's log ratios.
// Internal to the kernel: included by cpp/src/mutual_information.cpp only.
#pragma once

#if defined(__AVX2__)
#include <immintrin.h>
#endif
#include <cmath>

#include "common.hpp"
#include "mivs/mutual_information.hpp"
#include "mivs/histogram.hpp"

namespace mivs {
namespace {

/// s_k = dphi(Ibar_k)^T G_block phi(Ibar*_k) over the 4x4 bins the pixel touches:
/// dMI/dIbar_k (times N), the weight of pixel k in eq. (16) with eqs. (18), (19).
inline Scalar pixel_score(const Scalar* g, int stride, int index, const Weights4& dwa, const Weights4& wb) {
  const Scalar* r = g + index;
  const Weights4 u = dwa[0] * ConstArray4(r) + dwa[1] * ConstArray4(r + stride) +
                     dwa[2] * ConstArray4(r + 2 * stride) + dwa[3] * ConstArray4(r + 3 * stride);
  return (u * wb).sum();
}

/// The scores s_k of pass 2, the pixels taken in the grouped order of
/// ReferenceBins (by the first reference bin fb), or in AVX2 builds in pixel
/// order (run_pixels).
///
/// On the 4x4 bins from (fa, fb), s_k = dphi(t_k)^T G_block phi(t*_k) is a
/// polynomial of degree 2 in t_k and 3 in t*_k: s_k = sum_{a<3, m<4} C_am
/// t_k^a t*_k^m with C = P2^T D1^T G_block A P3 (bspline.hpp's Bernstein
/// matrices D1, A; P2, P3 from the power to the Bernstein basis), formed once
/// per pair and call and evaluated by Horner's rule (11 multiply-adds). Inside a
/// group only fa varies, so each of the 12 coefficients is a table over fa that
/// fits in one or two registers: AVX-512 builds look the 8 pixels of a vector up
/// with one permute per coefficient (at most 16 bins), portable builds (and more
/// bins) one pixel at a time. Signed terms: s_k is a difference of log ratios
/// in any basis; the power form adds no more than rounding (the oracle tests,
/// 1e-10).
class GroupedScores {
 public:
  GroupedScores(const std::vector<Scalar>& g, const JointHistogram& h)
      : nb_(h.n_bins), lanes_((nb_ + 7) / 8 * 8), c_(static_cast<std::size_t>(kCoefficients * nb_ * lanes_) + 8, 0.0) {
    const Eigen::Matrix<Scalar, 4, 4>& a = parzen_from_bernstein3();
    const Eigen::Matrix<Scalar, 4, 3>& d = parzen_d1_from_bernstein2();
    // bernstein2(t) = P2 (1, t, t^2), bernstein3(t) = P3 (1, t, t^2, t^3)
    const Eigen::Matrix<Scalar, 3, 3> p2 = (Eigen::Matrix<Scalar, 3, 3>() << 1, -2, 1, 0, 1, -1, 0, 0, 1).finished();
    const Eigen::Matrix<Scalar, 3, 4> left = p2.transpose() * d.transpose();
    const Eigen::Matrix<Scalar, 4, 4> right = a * bernstein3_from_power();
    table_ = align64(c_.data());
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
    offsets_.assign(static_cast<std::size_t>(16 * nb_ * nb_) + 8, 0.0);
    by_offset_ = align64(offsets_.data());
#endif
    for (int fb = 0; fb < nb_; ++fb) {
      for (int fa = 0; fa < nb_; ++fa) {
        // A pixel of the pair puts at least 1/36 of its weight on bin (fa + 1, fb + 1) (the
        // middle B-spline weights are >= 1/6): no mass there, no pixel to score.
        if (h.joint[h.bin_index(fa + 1, fb + 1)] <= 0.0) continue;
        const JointHistogram::ConstBlock gb(&g[h.bin_index(fa, fb)], Eigen::OuterStride<>(h.stride));
        const Eigen::Matrix<Scalar, 3, 4> c = left * gb * right;
        for (int i = 0; i < 3; ++i) {
          for (int m = 0; m < 4; ++m) coefficients(fb, 3 * m + i)[fa] = c(i, m);
        }
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
        for (int i = 0; i < 3; ++i) {
          for (int m = 0; m < 4; ++m) by_offset_[16 * (fa * nb_ + fb) + 4 * i + m] = c(i, m);
        }
#endif
      }
    }
  }
  GroupedScores(const GroupedScores&) = delete;  // table_ points into c_
  GroupedScores& operator=(const GroupedScores&) = delete;

  /// scores[p] for every place p of the grouped order, from the pixels' Ibar there
  /// (scores may be ibar: each place is read before it is written).
  void run(const Scalar* ibar, const ReferenceBins& bins, Scalar* scores) const {
    for (int fb = 0; fb < nb_; ++fb) {
      int p = bins.group[fb];
      const int end = bins.group[fb + 1];
#if defined(__AVX512F__) && defined(__AVX512DQ__)
      if (nb_ <= 8) p = run_avx512<false>(fb, p, end, ibar, bins, scores);
      if (nb_ > 8 && nb_ <= 16) p = run_avx512<true>(fb, p, end, ibar, bins, scores);
#endif
      const Scalar* q = coefficients(fb, 0);
      const int l = lanes_;
      for (; p < end; ++p) {
        const BinPosition a = bin_position(ibar[p], nb_);
        const Scalar t = a.t, ts = bins.t_sorted[p];
        const Scalar* qa = q + a.first;
        Scalar cm[4];
        for (int m = 0; m < 4; ++m) cm[m] = (qa[(3 * m + 2) * l] * t + qa[(3 * m + 1) * l]) * t + qa[3 * m * l];
        scores[p] = ((cm[3] * ts + cm[2]) * ts + cm[1]) * ts + cm[0];
      }
    }
  }

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// The scores of a run of `count` pixels in pixel order, from the moments offsets `pair`
  /// and the t that the histogram pass left for them (HistogramPass::keep; pixel c of the
  /// run in copy c mod 4, `copy_stride` apart) and their reference t* (`ts`): run_avx512's
  /// sums on 4 lanes. AVX2 has no 64-bit permute across a register to look the tables up
  /// by fa, so each pixel loads its pair's 12 coefficients as 3 vectors over m, forms the
  /// 4 cm by Horner's rule in t, and a 4 x 4 transposition turns them into vectors over
  /// pixels for the rule in t*. With no tables in registers, the grouped order would buy
  /// nothing: the pixels are taken as they come, with no Ibar to scatter into that order,
  /// no score to gather back from it and no bin position to find again.
  void run_pixels(const int* pair, const Scalar* t, int count, const Scalar* ts, std::size_t copy_stride,
                  Scalar* scores) const {
    // lane j's table: the offsets of copy j lie j copy_stride further on
    const Scalar* table[4];
    for (int j = 0; j < 4; ++j) table[j] = by_offset_ - static_cast<std::ptrdiff_t>(j * copy_stride);
    int c = 0;
    for (; c + 4 <= count; c += 4) {
      __m256d cm[4];  // pixel j: (cm_0 .. cm_3), then transposed
      for (int j = 0; j < 4; ++j) {
        const Scalar* q = table[j] + pair[c + j];  // C_0m, C_1m, C_2m, m = 0 .. 3
        const __m256d tj = _mm256_broadcast_sd(t + c + j);
        cm[j] = _mm256_fmadd_pd(_mm256_fmadd_pd(_mm256_load_pd(q + 8), tj, _mm256_load_pd(q + 4)), tj,
                                _mm256_load_pd(q));
      }
      transpose4(cm);  // cm[m]: cm_m of the four pixels
      const __m256d tsv = _mm256_loadu_pd(ts + c);
      _mm256_storeu_pd(scores + c, _mm256_fmadd_pd(
          _mm256_fmadd_pd(_mm256_fmadd_pd(cm[3], tsv, cm[2]), tsv, cm[1]), tsv, cm[0]));
    }
    for (; c < count; ++c) {  // the same multiply-adds, one pixel
      const Scalar* q = table[c % 4] + pair[c];
      Scalar cm[4];
      for (int m = 0; m < 4; ++m) cm[m] = std::fma(std::fma(q[8 + m], t[c], q[4 + m]), t[c], q[m]);
      scores[c] = std::fma(std::fma(std::fma(cm[3], ts[c], cm[2]), ts[c], cm[1]), ts[c], cm[0]);
    }
  }
#endif

 private:
  static constexpr int kCoefficients = 12;  ///< C_am, stored as coefficient 3 m + a

  /// The table over fa of coefficient i for the group fb (lanes_ values, 64-byte aligned).
  Scalar* coefficients(int fb, int i) { return table_ + (fb * kCoefficients + i) * lanes_; }
  const Scalar* coefficients(int fb, int i) const { return table_ + (fb * kCoefficients + i) * lanes_; }

#if defined(__AVX512F__) && defined(__AVX512DQ__)  // DQ: the 64-bit integer conversions
  /// The group's whole vectors of 8 pixels from place p on; returns the first place left.
  /// kTwo: the tables span two registers (9 to 16 bins).
  template <bool kTwo>
  int run_avx512(int fb, int p, int end, const Scalar* ibar, const ReferenceBins& bins, Scalar* scores) const {
    __m512d lo[kCoefficients], hi[kCoefficients];
    for (int i = 0; i < kCoefficients; ++i) {
      lo[i] = _mm512_load_pd(coefficients(fb, i));
      hi[i] = kTwo ? _mm512_load_pd(coefficients(fb, i) + 8) : lo[i];
    }
    auto lookup = [&](int i, __m512i fa) MIVS_ALWAYS_INLINE {
      return kTwo ? _mm512_permutex2var_pd(lo[i], fa, hi[i]) : _mm512_permutexvar_pd(fa, lo[i]);
    };
    const __m512i last = _mm512_set1_epi64(nb_ - 1);
    for (; p + 8 <= end; p += 8) {
      // bin_position, 8 pixels at once: the histogram pass stored ibar clamped to [0, nb]
      const __m512d v = _mm512_loadu_pd(ibar + p);
      const __m512i fa = _mm512_min_epi64(_mm512_cvttpd_epi64(v), last);
      const __m512d t = _mm512_sub_pd(v, _mm512_cvtepi64_pd(fa));
      const __m512d ts = _mm512_loadu_pd(&bins.t_sorted[p]);
      __m512d cm[4];
      for (int m = 0; m < 4; ++m) {
        const int i = 3 * m;
        cm[m] = _mm512_fmadd_pd(_mm512_fmadd_pd(lookup(i + 2, fa), t, lookup(i + 1, fa)), t, lookup(i, fa));
      }
      const __m512d s = _mm512_fmadd_pd(_mm512_fmadd_pd(_mm512_fmadd_pd(cm[3], ts, cm[2]), ts, cm[1]), ts, cm[0]);
      _mm512_storeu_pd(scores + p, s);
    }
    return p;
  }
#endif



  int nb_;
  int lanes_;  ///< table length per coefficient: nb_ rounded up to 8
  std::vector<Scalar> c_;
  Scalar* table_ = nullptr;
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// run_pixels' layout: pair (fa, fb) at the histogram pass's offset 16 (fa nb + fb), C_am at 4 a + m
  std::vector<Scalar> offsets_;
  Scalar* by_offset_ = nullptr;
#endif
};

}  // namespace
}  // namespace mivs
