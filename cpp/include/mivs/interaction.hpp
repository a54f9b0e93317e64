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

/// The same row written out into J[6] for the point (x, y) at depth 1/inv_z.
inline void image_jacobian(Scalar ix, Scalar iy, Scalar x, Scalar y, Scalar inv_z, Scalar* J) {
  J[0] = ix * inv_z;
  J[1] = iy * inv_z;
  J[2] = -(ix * x + iy * y) * inv_z;
  J[3] = -(ix * x * y + iy * (1.0 + y * y));
  J[4] = ix * (1.0 + x * x) + iy * x * y;
  J[5] = iy * x - ix * y;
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
