/// \file bspline.hpp
/// Cubic B-spline Parzen window phi = B3 and its derivatives [DM11, Sec. III-B-1, Fig. 3].
///
/// Symbols: t is the signed distance between a bin centre and a scaled
/// intensity; phi has support (-2, 2), is C2, and sums to one over the
/// integer bins (partition of unity), so the histograms of [DM11, eq. (13)]
/// need no renormalisation.
#pragma once

#include <algorithm>
#include <array>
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

/// The four bins a scaled intensity touches, with phi and its derivatives
/// with respect to the *intensity* (d/dIbar phi(i - Ibar) = -phi'(i - Ibar)).
struct BinWeights {
  int first;                ///< array index of the first bin (bin value first - 1)
  std::array<Scalar, 4> w;  ///< phi(i - Ibar) for i = first - 1 ... first + 2
  std::array<Scalar, 4> dw;   ///< d phi(i - Ibar) / d Ibar
  std::array<Scalar, 4> d2w;  ///< d2 phi(i - Ibar) / d Ibar^2
};

/// Weights of the scaled intensity ibar in [0, n_bins] (clamped there).
///
/// With ibar = b + t, b = min(floor(ibar), n_bins - 1) and t in [0, 1], the
/// touched bin values are b - 1 ... b + 2 and phi(i - ibar) = B3(b + m - 1 - ibar)
/// for m = 0..3, i.e. (1-t)^3/6, 2/3 - t^2 + t^3/2, B3(1 - t), t^3/6.
inline BinWeights bin_weights(Scalar ibar, int n_bins) {
  ibar = std::clamp(ibar, Scalar{0}, static_cast<Scalar>(n_bins));
  const int b = std::min(static_cast<int>(ibar), n_bins - 1);
  const Scalar t = ibar - b;
  const Scalar s = 1.0 - t;
  BinWeights r;
  r.first = b;  // bin value b - 1 is stored at array index b
  r.w = {s * s * s / 6.0, 2.0 / 3.0 - t * t + 0.5 * t * t * t,
         2.0 / 3.0 - s * s + 0.5 * s * s * s, t * t * t / 6.0};
  r.dw = {-0.5 * s * s, -2.0 * t + 1.5 * t * t, 2.0 * s - 1.5 * s * s, 0.5 * t * t};
  r.d2w = {s, -2.0 + 3.0 * t, 1.0 - 3.0 * t, t};
  return r;
}

}  // namespace mivs
