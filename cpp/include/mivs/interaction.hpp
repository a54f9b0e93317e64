/// \file interaction.hpp
/// Interaction matrix of an image point and the second-order image motion,
/// for a point at depth Z [DM11, Sec. IV-A].
///
/// Symbols: (x, y) normalised image coordinates, inv_z = 1/Z. All twists follow
/// types.hpp: (v, w) in the camera frame, pose update w_T_c <- w_T_c expm(v).
#pragma once

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "mivs/types.hpp"

namespace mivs {

/// Rows of L_x, the interaction matrix of the point (x, y):
/// d(x, y)/dt = L_x v for a static scene point [DM11, Sec. IV-A].
struct PointInteraction {
  RowVector6 lx;
  RowVector6 ly;
};

inline PointInteraction point_interaction(Scalar x, Scalar y, Scalar inv_z) {
  PointInteraction L;
  L.lx << -inv_z, 0.0, x * inv_z, x * y, -(1.0 + x * x), y;
  L.ly << 0.0, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x;
  return L;
}

/// J_I_v = -(dI/dx L_x + dI/dy L_y): the change of the intensity seen at a
/// *fixed* pixel when the camera moves with v (brightness constancy). The
/// paper's eq. (19) carries the opposite sign; this one is the physical one,
/// checked by finite differences of rendered images in tests/python.
inline RowVector6 image_jacobian(Scalar ix, Scalar iy, const PointInteraction& L) {
  return -(ix * L.lx + iy * L.ly);
}

/// The same row written out into J[6] for the point (x, y) at depth 1/inv_z.
inline void image_jacobian(Scalar ix, Scalar iy, Scalar x, Scalar y, Scalar inv_z, Scalar* J) {
  J[0] = ix * inv_z;
  J[1] = iy * inv_z;
  J[2] = -(ix * x + iy * y) * inv_z;
  J[3] = -(ix * x * y + iy * (1.0 + y * y));
  J[4] = ix * (1.0 + x * x) + iy * x * y;
  J[5] = iy * x - ix * y;
}

namespace detail {

/// The moments of add_row_jacobian_sum, kLanes partial sums each (sum_lanes); pixel c's
/// weight is a[c], or a[index[c]] with an index.
template <bool kDepthMap>
inline void row_moments(const Scalar* p, Eigen::Index stride, int count, const Scalar* a, const int* index,
                        Scalar x0, Scalar inv_px, const Scalar* inv_depth, Scalar* out) {
  constexpr int kSums = kDepthMap ? 8 : 5;
  Scalar acc[kSums][kLanes] = {};
  auto add = [&](int c, int l) MIVS_ALWAYS_INLINE {
    const Scalar ak = index != nullptr ? a[index[c]] : a[c];
    const Scalar ac = ak * (p[c + 1] - p[c - 1]);  // 2 a Ix / px
    const Scalar bc = ak * (p[c + stride] - p[c - stride]);
    const Scalar x = x0 + c * inv_px;
    acc[0][l] += ac;
    acc[1][l] += bc;
    acc[2][l] += ac * x;
    acc[3][l] += bc * x;
    acc[4][l] += ac * x * x;
    if constexpr (kDepthMap) {
      acc[5][l] += ac * inv_depth[c];
      acc[6][l] += bc * inv_depth[c];
      acc[7][l] += ac * x * inv_depth[c];
    }
  };
  int c = 0;
#if defined(__AVX512F__)
  if constexpr (!kDepthMap && kLanes == 8) {
    // the same sums, lane l of each register holding acc[.][l]: the compiler's own
    // code for the loop below keeps 4-wide halves and forms x from integers
    __m512d s[kSums];
    for (int j = 0; j < kSums; ++j) s[j] = _mm512_setzero_pd();
    const __m512d step = _mm512_set1_pd(kLanes), scale = _mm512_set1_pd(inv_px), origin = _mm512_set1_pd(x0);
    __m512d column = _mm512_set_pd(7, 6, 5, 4, 3, 2, 1, 0);  // c + l, exact
    for (; c + kLanes <= count; c += kLanes, column = _mm512_add_pd(column, step)) {
      const __m512d x = _mm512_fmadd_pd(column, scale, origin);
      const __m512d w = index != nullptr
                            ? _mm512_i32gather_pd(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(index + c)), a, 8)
                            : _mm512_loadu_pd(a + c);
      const __m512d ac = _mm512_mul_pd(w, _mm512_sub_pd(_mm512_loadu_pd(p + c + 1), _mm512_loadu_pd(p + c - 1)));
      const __m512d bc =
          _mm512_mul_pd(w, _mm512_sub_pd(_mm512_loadu_pd(p + c + stride), _mm512_loadu_pd(p + c - stride)));
      const __m512d acx = _mm512_mul_pd(ac, x);
      s[0] = _mm512_add_pd(s[0], ac);
      s[1] = _mm512_add_pd(s[1], bc);
      s[2] = _mm512_add_pd(s[2], acx);
      s[3] = _mm512_fmadd_pd(bc, x, s[3]);
      s[4] = _mm512_fmadd_pd(acx, x, s[4]);
    }
    for (int j = 0; j < kSums; ++j) _mm512_storeu_pd(acc[j], s[j]);
  }
#endif
  for (; c + kLanes <= count; c += kLanes) {
    for (int l = 0; l < kLanes; ++l) add(c + l, l);
  }
  for (int l = 0; c < count; ++c, ++l) add(c, l);
  for (int j = 0; j < kSums; ++j) out[j] = sum_lanes(acc[j]);
}

}  // namespace detail

/// Adds to g[6] the sum over one run of pixels of a_k J_I_v,k, the image
/// Jacobian of `image` (row-major, `stride` values per row) at the pixels
/// (row, col + c), c < count, for a plane at constant depth 1/inv_z, or at the
/// per-pixel depths 1/inv_depth[c] when inv_depth is not null; a_k = a[c], or
/// a[index[c]] when index is not null (MI scores left in another order).
///
/// With J_I_v written out (image_jacobian), the row has one y, and the six
/// sums need only five moments of x per pixel,
///   A = sum a Ix, B = sum a Iy, Ax = sum a Ix x, Bx = sum a Iy x, Axx = sum a Ix x^2,
/// plus Az = sum a Ix / Z, Bz, Axz with a depth map; Ix, Iy are the central
/// differences of image_gradient.hpp in metric units (times px, py).
inline void add_row_jacobian_sum(const Scalar* image, Eigen::Index stride, int row, int col, int count,
                                 const Scalar* a, const Intrinsics& cam, Scalar inv_z, const Scalar* inv_depth,
                                 Scalar* g, const int* index = nullptr) {
  const Scalar* p = image + row * stride + col;
  const Scalar inv_px = 1.0 / cam.px;
  const Scalar x0 = (col - cam.u0) * inv_px, y = (row - cam.v0) / cam.py;
  Scalar m[8] = {};
  if (inv_depth != nullptr) {
    detail::row_moments<true>(p, stride, count, a, index, x0, inv_px, inv_depth, m);
  } else {
    detail::row_moments<false>(p, stride, count, a, index, x0, inv_px, nullptr, m);
  }
  Scalar sa = m[0], sb = m[1], sax = m[2], sbx = m[3], saxx = m[4], saz = m[5], sbz = m[6], saxz = m[7];
  const Scalar fx = 0.5 * cam.px, fy = 0.5 * cam.py;
  sa *= fx, sax *= fx, saxx *= fx, saz *= fx, saxz *= fx;
  sb *= fy, sbx *= fy, sbz *= fy;
  if (inv_depth != nullptr) inv_z = 0.0;  // the *z sums hold 1/Z
  g[0] += inv_z * sa + saz;
  g[1] += inv_z * sb + sbz;
  g[2] -= inv_z * (sax + y * sb) + saxz + y * sbz;
  g[3] -= y * sax + (1.0 + y * y) * sb;
  g[4] += sa + saxx + y * sbx;
  g[5] += sbx - y * sa;
}

/// Hessians of the inverse image motion, x_old = g(v, x), for a fronto-parallel
/// plane at depth Z (the constant-depth assumption of [DM11, Sec. IV-A]).
///
/// g maps a pixel of the image taken after the motion expm(v) to the pixel of
/// the current image that saw the same scene point; dg/dv = -L_x and
/// I_after(x) = I(g(v, x)). The intensity at a fixed pixel therefore has the
/// second derivative  d2I/dv2 = dI/dx Gx + dI/dy Gy + L^T (nabla^2 I) L,
/// the exact counterpart of the printed eq. (20). The entries below were
/// derived symbolically by tools/derive_warp_hessian.py (expm included).
/// Adds cx Gx + cy Gy to the upper triangle of h, where Gx = d2g_x/dv2 and
/// Gy = d2g_y/dv2 (the entries not written are zero).
inline void add_warp_hessian(Scalar x, Scalar y, Scalar inv_z, Scalar cx, Scalar cy, Matrix6& h) {
  const Scalar xx = x * x, yy = y * y, xy = x * y;
  const Scalar zx = cx * inv_z, zy = cy * inv_z;
  h(0, 4) += 0.5 * (zx * x + zy * y);
  h(0, 5) += 0.5 * zy;
  h(1, 3) += -0.5 * (zx * x + zy * y);
  h(1, 5) += -0.5 * zx;
  h(2, 3) += zx * xy + 0.5 * zy * (2.0 * yy + 1.0);
  h(2, 4) += -0.5 * zx * (2.0 * xx + 1.0) - zy * xy;
  h(2, 5) += zx * y - zy * x;
  h(3, 3) += cx * x * (2.0 * yy + 1.0) + cy * 2.0 * y * (yy + 1.0);
  h(3, 4) += -0.5 * (cx * y * (4.0 * xx + 1.0) + cy * x * (4.0 * yy + 1.0));
  h(3, 5) += -0.5 * cx * (xx - 2.0 * yy - 1.0) - 1.5 * cy * xy;
  h(4, 4) += cx * 2.0 * x * (xx + 1.0) + cy * y * (2.0 * xx + 1.0);
  h(4, 5) += -1.5 * cx * xy + 0.5 * cy * (2.0 * xx - yy + 1.0);
  h(5, 5) += -cx * x - cy * y;
}

struct WarpHessian {
  Matrix6 gx;  ///< d2 g_x / dv2
  Matrix6 gy;  ///< d2 g_y / dv2
};

inline WarpHessian warp_hessian(Scalar x, Scalar y, Scalar inv_z) {
  WarpHessian w{Matrix6::Zero(), Matrix6::Zero()};
  add_warp_hessian(x, y, inv_z, 1.0, 0.0, w.gx);
  add_warp_hessian(x, y, inv_z, 0.0, 1.0, w.gy);
  w.gx.triangularView<Eigen::StrictlyLower>() = w.gx.transpose();
  w.gy.triangularView<Eigen::StrictlyLower>() = w.gy.transpose();
  return w;
}

}  // namespace mivs
