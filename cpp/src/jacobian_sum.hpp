// JacobianSum: sum_k a_k J_I_v,k over runs of pixels, the gradient pass of the MI and SSD kernels.
// Internal to the kernel (cpp/src): not part of the public headers.
#pragma once

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include <algorithm>

#include "mivs/interaction.hpp"
#include "mivs/types.hpp"
#include "simd.hpp"

namespace mivs {

/// Sums a_k J_I_v,k over runs of pixels, J_I_v,k the image Jacobian (image_jacobian) of
/// `image` (row-major, `stride` values per row) at pixel k, for a plane at constant depth
/// 1/inv_z or, with a depth map, at per-pixel depths.
///
/// With J_I_v written out, a run (one row, one y) needs only five moments of x per pixel,
///   A = sum a Ix, B = sum a Iy, Ax = sum a Ix x, Bx = sum a Iy x, Axx = sum a Ix x^2,
/// plus Az = sum a Ix / Z, Bz, Axz with a depth map; Ix, Iy are the central differences
/// of image_gradient.hpp in metric units (times px, py). Each run's moments stay kLanes
/// partial sums, which add_run weights by the run's y and adds to six lane-wise sums, one
/// per twist component; finish() sums the lanes once, in a fixed order, so the result
/// depends on the input only.
class JacobianSum {
 public:
  JacobianSum(const Intrinsics& cam, Scalar inv_z)
      : cam_(cam), inv_px_(1.0 / cam.px), inv_py_(1.0 / cam.py), inv_z_(inv_z) {}

  /// Adds the run of pixels (row, col + c), c < count, with weights a_k = a[c], or
  /// a[index[c]] when index is not null (MI scores left in another order), at the depths
  /// 1/inv_depth[c] when inv_depth is not null (then every run must have them).
  void add_run(const Scalar* image, Eigen::Index stride, int row, int col, int count, const Scalar* a,
               const int* index, const Scalar* inv_depth) {
    const Scalar* p = image + row * stride + col;
    const Scalar x0 = (col - cam_.u0) * inv_px_, y = (row - cam_.v0) * inv_py_;
    alignas(64) Scalar m[8][kLanes];
    if (inv_depth != nullptr) {
      depth_map_ = true;
      moments<true>(p, stride, count, a, index, x0, inv_depth, m);
    } else {
      moments<false>(p, stride, count, a, index, x0, nullptr, m);
    }
    const Scalar fx = 0.5 * cam_.px, fy = 0.5 * cam_.py, yy = 1.0 + y * y;
    for (int l = 0; l < kLanes; ++l) {
      const Scalar sa = fx * m[0][l], sb = fy * m[1][l], sax = fx * m[2][l], sbx = fy * m[3][l];
      const Scalar saxx = fx * m[4][l];
      // g[0 .. 2] before the factor 1/Z of constant depth, or with the per-pixel 1/Z
      const Scalar za = inv_depth != nullptr ? fx * m[5][l] : sa;
      const Scalar zb = inv_depth != nullptr ? fy * m[6][l] : sb;
      const Scalar zax = inv_depth != nullptr ? fx * m[7][l] : sax;
      acc_[0][l] += za;
      acc_[1][l] += zb;
      acc_[2][l] -= zax + y * zb;
      acc_[3][l] -= y * sax + yy * sb;
      acc_[4][l] += sa + saxx + y * sbx;
      acc_[5][l] += sbx - y * sa;
    }
  }

  /// g[6] += the sums of the runs added, in raw units (dI/dv).
  void finish(Scalar* g) const {
    const Scalar iz = depth_map_ ? 1.0 : inv_z_;
    for (int d = 0; d < 6; ++d) g[d] += (d < 3 ? iz : 1.0) * sum_lanes(acc_[d]);
  }

 private:
  /// m[j][l]: lane l of the run's moment j (A, B, Ax, Bx, Axx, then Az, Bz, Axz), pixel c
  /// in lane c mod kLanes; a 2 Ix / px and a 2 Iy / py before the factors of add_run.
  template <bool kDepthMap>
  void moments(const Scalar* p, Eigen::Index stride, int count, const Scalar* a, const int* index, Scalar x0,
               const Scalar* inv_depth, Scalar (&m)[8][kLanes]) const {
    constexpr int kSums = kDepthMap ? 8 : 5;
    int c = 0;
#if defined(__AVX512F__)
    if constexpr (kLanes == 8) {
      __m512d s[kSums];
      for (int j = 0; j < kSums; ++j) s[j] = _mm512_setzero_pd();
      const __m512d step = _mm512_set1_pd(kLanes), scale = _mm512_set1_pd(inv_px_), origin = _mm512_set1_pd(x0);
      __m512d column = _mm512_set_pd(7, 6, 5, 4, 3, 2, 1, 0);  // c + l, exact
      auto add = [&](__mmask8 k) MIVS_ALWAYS_INLINE {  // k: the lanes in the run (others load zero)
        const __m512d x = _mm512_fmadd_pd(column, scale, origin);
        const __m512d w =
            index != nullptr
                ? _mm512_mask_i32gather_pd(_mm512_setzero_pd(), k, _mm256_maskz_loadu_epi32(k, index + c), a, 8)
                : _mm512_maskz_loadu_pd(k, a + c);
        const __m512d ac =
            _mm512_mul_pd(w, _mm512_sub_pd(_mm512_maskz_loadu_pd(k, p + c + 1), _mm512_maskz_loadu_pd(k, p + c - 1)));
        const __m512d bc = _mm512_mul_pd(
            w, _mm512_sub_pd(_mm512_maskz_loadu_pd(k, p + c + stride), _mm512_maskz_loadu_pd(k, p + c - stride)));
        const __m512d acx = _mm512_mul_pd(ac, x);
        s[0] = _mm512_add_pd(s[0], ac);
        s[1] = _mm512_add_pd(s[1], bc);
        s[2] = _mm512_add_pd(s[2], acx);
        s[3] = _mm512_fmadd_pd(bc, x, s[3]);
        s[4] = _mm512_fmadd_pd(acx, x, s[4]);
        if constexpr (kDepthMap) {
          const __m512d iz = _mm512_maskz_loadu_pd(k, inv_depth + c);
          s[5] = _mm512_fmadd_pd(ac, iz, s[5]);
          s[6] = _mm512_fmadd_pd(bc, iz, s[6]);
          s[7] = _mm512_fmadd_pd(acx, iz, s[7]);
        }
        column = _mm512_add_pd(column, step);
      };
      for (; c + kLanes <= count; c += kLanes) add(0xff);  // plain loads: the mask is a constant
      if (c < count) add(static_cast<__mmask8>((1u << (count - c)) - 1));  // the last vector, masked
      for (int j = 0; j < kSums; ++j) _mm512_store_pd(m[j], s[j]);
      return;
    }
#elif defined(__AVX2__)
    if constexpr (kLanes == 8) {  // the AVX-512 loop in two halves of 4 lanes: the same sums, lane by lane
      __m256d s[kSums][2];
      for (int j = 0; j < kSums; ++j) s[j][0] = s[j][1] = _mm256_setzero_pd();
      const __m256d step = _mm256_set1_pd(kLanes), scale = _mm256_set1_pd(inv_px_), origin = _mm256_set1_pd(x0);
      __m256d column[2] = {_mm256_set_pd(3, 2, 1, 0), _mm256_set_pd(7, 6, 5, 4)};  // c + l, exact
      // lanes 4 h .. 4 h + 3 (pixels q = c + 4 h on); `lanes` of them in the run, the others load zero
      auto add = [&](int h, int lanes) MIVS_ALWAYS_INLINE {
        const int q = c + 4 * h;
        const __m256i k = _mm256_cmpgt_epi64(_mm256_set1_epi64x(lanes), _mm256_set_epi64x(3, 2, 1, 0));
        auto load = [&](const Scalar* v) MIVS_ALWAYS_INLINE {
          return lanes == 4 ? _mm256_loadu_pd(v) : _mm256_maskload_pd(v, k);
        };
        const __m256d x = _mm256_fmadd_pd(column[h], scale, origin);
        __m256d w;
        if (index != nullptr) {  // four loads: faster than a gather on AMD's cores, and the same values
          const int* at = index + q;
          w = lanes == 4 ? _mm256_setr_pd(a[at[0]], a[at[1]], a[at[2]], a[at[3]])
                         : _mm256_setr_pd(a[at[0]], lanes > 1 ? a[at[1]] : 0.0, lanes > 2 ? a[at[2]] : 0.0, 0.0);
        } else {
          w = load(a + q);
        }
        const __m256d ac = _mm256_mul_pd(w, _mm256_sub_pd(load(p + q + 1), load(p + q - 1)));
        const __m256d bc = _mm256_mul_pd(w, _mm256_sub_pd(load(p + q + stride), load(p + q - stride)));
        const __m256d acx = _mm256_mul_pd(ac, x);
        s[0][h] = _mm256_add_pd(s[0][h], ac);
        s[1][h] = _mm256_add_pd(s[1][h], bc);
        s[2][h] = _mm256_add_pd(s[2][h], acx);
        s[3][h] = _mm256_fmadd_pd(bc, x, s[3][h]);
        s[4][h] = _mm256_fmadd_pd(acx, x, s[4][h]);
        if constexpr (kDepthMap) {
          const __m256d iz = load(inv_depth + q);
          s[5][h] = _mm256_fmadd_pd(ac, iz, s[5][h]);
          s[6][h] = _mm256_fmadd_pd(bc, iz, s[6][h]);
          s[7][h] = _mm256_fmadd_pd(acx, iz, s[7][h]);
        }
        column[h] = _mm256_add_pd(column[h], step);
      };
      for (; c + kLanes <= count; c += kLanes) {
        add(0, 4);
        add(1, 4);
      }
      if (c < count) {  // the last pixels, masked
        add(0, std::min(count - c, 4));
        if (count - c > 4) add(1, count - c - 4);
      }
      for (int j = 0; j < kSums; ++j) {
        _mm256_store_pd(m[j], s[j][0]);
        _mm256_store_pd(m[j] + 4, s[j][1]);
      }
      return;
    }
#endif
    for (int j = 0; j < kSums; ++j) {
      for (int l = 0; l < kLanes; ++l) m[j][l] = 0.0;
    }
    for (int l = 0; c < count; ++c, l = (l + 1) % kLanes) {
      const Scalar ak = index != nullptr ? a[index[c]] : a[c];
      const Scalar ac = ak * (p[c + 1] - p[c - 1]);
      const Scalar bc = ak * (p[c + stride] - p[c - stride]);
      const Scalar x = x0 + c * inv_px_;
      const Scalar acx = ac * x;
      m[0][l] += ac;
      m[1][l] += bc;
      m[2][l] += acx;
      m[3][l] += bc * x;
      m[4][l] += acx * x;
      if constexpr (kDepthMap) {
        m[5][l] += ac * inv_depth[c];
        m[6][l] += bc * inv_depth[c];
        m[7][l] += acx * inv_depth[c];
      }
    }
  }

  Intrinsics cam_;
  Scalar inv_px_, inv_py_, inv_z_;
  bool depth_map_ = false;
  alignas(64) Scalar acc_[6][kLanes] = {};
};

}  // namespace mivs
