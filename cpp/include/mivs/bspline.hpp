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
  // branch-free, unlike std::clamp; max(0, NaN) is 0, so a NaN lands in bin 0 (the passes
  // read before they check, validate.hpp: out_of_range, and must stay in bounds)
  ibar = std::min(std::max(Scalar{0}, ibar), static_cast<Scalar>(n_bins));
  const int b = std::min(static_cast<int>(ibar), n_bins - 1);
  return {b, ibar - b};
}

/// Four Parzen weights (an Eigen array, so that the 4x4 histogram blocks use SIMD).
using Weights4 = Eigen::Array<Scalar, 4, 1>;

/// phi(i - ibar) for the four touched bins: B3(1 + t), B3(t), B3(1 - t), B3(2 - t).
/// (Products with 1/6 rather than divisions: this runs twice per pixel and call.)
inline Weights4 parzen_weights(Scalar t) {
  constexpr Scalar kSixth = 1.0 / 6.0, kTwoThirds = 2.0 / 3.0;
  const Scalar s = 1.0 - t, t2 = t * t, s2 = s * s;
  return Weights4(kSixth * s2 * s, kTwoThirds + t2 * (0.5 * t - 1.0), kTwoThirds + s2 * (0.5 * s - 1.0),
                  kSixth * t2 * t);
}

/// d phi(i - ibar) / d ibar = -phi'(i - ibar) for the four touched bins.
inline Weights4 parzen_weights_d1(Scalar t) {
  const Scalar s = 1.0 - t;
  return Weights4(-0.5 * s * s, t * (1.5 * t - 2.0), s * (2.0 - 1.5 * s), 0.5 * t * t);
}

/// Bernstein form of the same weights, for the kernels' per-pair moments.
///
/// On one bin interval each weight is a cubic in t with non-negative Bernstein
/// coefficients: parzen_weights(t) = kParzenFromBernstein3 * bernstein3(t),
/// with bernstein3(t) = (s^3, s^2 t, s t^2, t^3), s = 1 - t (the binomial
/// factors are folded into the matrix). Sums of bernstein3 products are sums of
/// non-negative terms, so histograms formed from them lose no precision.
inline Weights4 bernstein3(Scalar t) {
  const Scalar s = 1.0 - t, s2 = s * s, t2 = t * t;
  return Weights4(s2 * s, s2 * t, s * t2, t2 * t);
}

/// The B-spline-to-Bernstein matrix of bernstein3 (row m: bin first + m).
inline const Eigen::Matrix<Scalar, 4, 4>& parzen_from_bernstein3() {
  static const Eigen::Matrix<Scalar, 4, 4> a = (Eigen::Matrix<Scalar, 4, 4>() <<
      1.0 / 6.0, 0.0, 0.0, 0.0,
      2.0 / 3.0, 2.0, 1.0, 1.0 / 6.0,
      1.0 / 6.0, 1.0, 2.0, 2.0 / 3.0,
      0.0, 0.0, 0.0, 1.0 / 6.0).finished();
  return a;
}

/// bernstein3(t) = bernstein3_from_power() * (1, t, t^2, t^3): signed entries, so sums
/// formed in the power basis cancel where a Bernstein term is much smaller than its terms.
inline const Eigen::Matrix<Scalar, 4, 4>& bernstein3_from_power() {
  static const Eigen::Matrix<Scalar, 4, 4> p = (Eigen::Matrix<Scalar, 4, 4>() <<
      1.0, -3.0, 3.0, -1.0,
      0.0, 1.0, -2.0, 1.0,
      0.0, 0.0, 1.0, -1.0,
      0.0, 0.0, 0.0, 1.0).finished();
  return p;
}

/// (s^2, s t, t^2): parzen_weights_d1(t) = parzen_d1_from_bernstein2() * bernstein2(t).
inline Eigen::Array<Scalar, 3, 1> bernstein2(Scalar t) {
  const Scalar s = 1.0 - t;
  return Eigen::Array<Scalar, 3, 1>(s * s, s * t, t * t);
}

inline const Eigen::Matrix<Scalar, 4, 3>& parzen_d1_from_bernstein2() {
  static const Eigen::Matrix<Scalar, 4, 3> d = (Eigen::Matrix<Scalar, 4, 3>() <<
      -0.5, 0.0, 0.0,
      0.0, -2.0, -0.5,
      0.5, 2.0, 0.0,
      0.0, 0.0, 0.5).finished();
  return d;
}

/// d2 phi(i - ibar) / d ibar^2 = phi''(i - ibar) for the four touched bins.
inline Weights4 parzen_weights_d2(Scalar t) {
  return Weights4(1.0 - t, -2.0 + 3.0 * t, 1.0 - 3.0 * t, t);
}

}  // namespace mivs
