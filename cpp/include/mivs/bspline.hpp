/// \file bspline.hpp
/// Cubic B-spline Parzen window phi = B3 and its derivatives [DM11, Sec. III-B-1, Fig. 3].
///
/// Symbols: t is the signed distance between a bin centre and a scaled
/// intensity; phi has support (-2, 2), is C2, and sums to one over the
/// integer bins (partition of unity), so the histograms of [DM11, eq. (13)]
/// need no renormalisation.
#pragma once

#include <algorithm>
#include <cmath>

#include "mivs/types.hpp"

namespace mivs {

/// phi(t) = B3(t): 2/3 - t^2 + |t|^3/2 for |t| < 1, (2 - |t|)^3/6 for 1 <= |t| < 2.
inline Scalar bspline3(Scalar t) {
  const Scalar a = std::abs(t);
  if (a < 1.0) return 2.0 / 3.0 - a * a + 0.5 * a * a * a;
  if (a < 2.0) return (2.0 - a) * (2.0 - a) * (2.0 - a) / 6.0;
  return 0.0;
}

/// phi'(t), derivative of bspline3 with respect to t.
inline Scalar bspline3_d1(Scalar t) {
  const Scalar a = std::abs(t);
  const Scalar sign = t < 0.0 ? -1.0 : 1.0;
  if (a < 1.0) return sign * (-2.0 * a + 1.5 * a * a);
  if (a < 2.0) return sign * (-0.5 * (2.0 - a) * (2.0 - a));
  return 0.0;
}

/// phi''(t), second derivative of bspline3 (continuous, piecewise linear).
inline Scalar bspline3_d2(Scalar t) {
  const Scalar a = std::abs(t);
  if (a < 1.0) return -2.0 + 3.0 * a;
  if (a < 2.0) return 2.0 - a;
  return 0.0;
}

/// Where a scaled intensity falls: ibar = first + t, t in [0, 1].
///
/// The cubic kernel touches the bin values first - 1 ... first + 2, stored at
/// array indices first ... first + 3 (see types.hpp). ibar is clamped to
/// [0, n_bins], and first to n_bins - 1 so that ibar = n_bins has t = 1.
struct BinPosition {
  int first;
  Scalar t;
};

inline BinPosition bin_position(Scalar ibar, int n_bins) {
  ibar = std::clamp(ibar, Scalar{0}, static_cast<Scalar>(n_bins));
  const int b = std::min(static_cast<int>(ibar), n_bins - 1);
  return {b, ibar - b};
}

/// Four Parzen weights (an Eigen array, so that the 4x4 histogram blocks use SIMD).
using Weights4 = Eigen::Array<Scalar, 4, 1>;

/// phi(i - ibar) for the four touched bins: B3(1 + t), B3(t), B3(1 - t), B3(2 - t).
inline Weights4 parzen_weights(Scalar t) {
  const Scalar s = 1.0 - t;
  return Weights4(s * s * s / 6.0, 2.0 / 3.0 - t * t + 0.5 * t * t * t,
                  2.0 / 3.0 - s * s + 0.5 * s * s * s, t * t * t / 6.0);
}

/// d phi(i - ibar) / d ibar = -phi'(i - ibar) for the four touched bins.
inline Weights4 parzen_weights_d1(Scalar t) {
  const Scalar s = 1.0 - t;
  return Weights4(-0.5 * s * s, -2.0 * t + 1.5 * t * t, 2.0 * s - 1.5 * s * s, 0.5 * t * t);
}

/// d2 phi(i - ibar) / d ibar^2 = phi''(i - ibar) for the four touched bins.
inline Weights4 parzen_weights_d2(Scalar t) {
  return Weights4(1.0 - t, -2.0 + 3.0 * t, 1.0 - 3.0 * t, t);
}

}  // namespace mivs
