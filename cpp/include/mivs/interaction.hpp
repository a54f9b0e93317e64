/// \file interaction.hpp
/// Interaction matrix of an image point and the second-order image motion,
/// for a point at depth Z [DM11, Sec. IV-A].
///
/// Symbols: (x, y) normalised image coordinates, inv_z = 1/Z. All twists follow
/// types.hpp: (v, w) in the camera frame, pose update w_T_c <- w_T_c expm(v).
#pragma once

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

/// Hessians of the inverse image motion, x_old = g(v, x), for a fronto-parallel
/// plane at depth Z (the constant-depth assumption of [DM11, Sec. IV-A]).
///
/// g maps a pixel of the image taken after the motion expm(v) to the pixel of
/// the current image that saw the same scene point; dg/dv = -L_x and
/// I_after(x) = I(g(v, x)). The intensity at a fixed pixel therefore has the
/// second derivative  d2I/dv2 = dI/dx Gx + dI/dy Gy + L^T (nabla^2 I) L,
/// the exact counterpart of the printed eq. (20). The entries below were
/// derived symbolically by tools/derive_warp_hessian.py (expm included).
struct WarpHessian {
  Matrix6 gx;  ///< d2 g_x / dv2
  Matrix6 gy;  ///< d2 g_y / dv2
};

inline WarpHessian warp_hessian(Scalar x, Scalar y, Scalar inv_z) {
  WarpHessian w;
  Matrix6& a = w.gx;
  Matrix6& b = w.gy;
  a.setZero();
  b.setZero();
  const Scalar xx = x * x, yy = y * y, xy = x * y;
  a(0, 4) = 0.5 * inv_z * x;
  a(1, 3) = -0.5 * inv_z * x;
  a(1, 5) = -0.5 * inv_z;
  a(2, 3) = inv_z * xy;
  a(2, 4) = -0.5 * inv_z * (2.0 * xx + 1.0);
  a(2, 5) = inv_z * y;
  a(3, 3) = x * (2.0 * yy + 1.0);
  a(3, 4) = -0.5 * y * (4.0 * xx + 1.0);
  a(3, 5) = -0.5 * (xx - 2.0 * yy - 1.0);
  a(4, 4) = 2.0 * x * (xx + 1.0);
  a(4, 5) = -1.5 * xy;
  a(5, 5) = -x;
  b(0, 4) = 0.5 * inv_z * y;
  b(0, 5) = 0.5 * inv_z;
  b(1, 3) = -0.5 * inv_z * y;
  b(2, 3) = 0.5 * inv_z * (2.0 * yy + 1.0);
  b(2, 4) = -inv_z * xy;
  b(2, 5) = -inv_z * x;
  b(3, 3) = 2.0 * y * (yy + 1.0);
  b(3, 4) = -0.5 * x * (4.0 * yy + 1.0);
  b(3, 5) = -1.5 * xy;
  b(4, 4) = y * (2.0 * xx + 1.0);
  b(4, 5) = 0.5 * (2.0 * xx - yy + 1.0);
  b(5, 5) = -y;
  a.template triangularView<Eigen::StrictlyLower>() = a.transpose();
  b.template triangularView<Eigen::StrictlyLower>() = b.transpose();
  return w;
}

}  // namespace mivs
