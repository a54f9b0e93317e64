/// \file image_gradient.hpp
/// First and second image derivatives by central differences, in pixel units
/// (d/du along columns, d/dv along rows) [DM11, eqs. (19), (20)].
///
/// They are taken on the prefiltered image (Sec. III-B-2), so the 3-point
/// stencils see a smooth signal; callers convert to metric units with
/// to_metric(). Every stencil reaches one pixel, hence kBorder.
#pragma once

#include "mivs/types.hpp"

namespace mivs {

/// Pixels this close to the image edge have no central difference and are
/// left out of every sum that needs a derivative.
inline constexpr int kBorder = 1;

/// Gradient (dI/du, dI/dv) at row r, column c; needs kBorder <= r, c < size - kBorder.
struct PixelGradient {
  Scalar du;
  Scalar dv;
};

inline PixelGradient gradient_at(const Scalar* img, Eigen::Index stride, Eigen::Index r,
                                 Eigen::Index c) {
  const Scalar* p = img + r * stride + c;
  return {0.5 * (p[1] - p[-1]), 0.5 * (p[stride] - p[-stride])};
}

/// Second derivatives (d2I/du2, d2I/dudv, d2I/dv2) at row r, column c.
struct PixelHessian {
  Scalar uu;
  Scalar uv;
  Scalar vv;
};

inline PixelHessian hessian_at(const Scalar* img, Eigen::Index stride, Eigen::Index r,
                               Eigen::Index c) {
  const Scalar* p = img + r * stride + c;
  return {p[1] - 2.0 * p[0] + p[-1], 0.25 * (p[stride + 1] - p[stride - 1] - p[-stride + 1] + p[-stride - 1]),
          p[stride] - 2.0 * p[0] + p[-stride]};
}

}  // namespace mivs
