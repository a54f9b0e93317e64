/// \file types.hpp
/// Scalar and matrix types, and the conventions every other file follows.
///
/// Conventions (the single place they are written down):
/// - Camera frame: x right, y down, z forward (computer-vision convention).
/// - Twist: v = (vx, vy, vz, wx, wy, wz), translation first, expressed in the
///   camera frame, in m/s and rad/s. A pose moves as w_T_c <- w_T_c * expm(v dt).
/// - Images are row-major (H, W) arrays of intensities in [0, 255]; row r,
///   column c is the pixel (u, v) = (c, r), with (0, 0) the centre of the
///   top-left pixel.
/// - Normalised image coordinates: x = (u - u0) / px, y = (v - v0) / py.
/// - Histogram bins: an intensity I is scaled to Ibar = I * Nc / 255 in
///   [0, Nc] [DM11, eq. (12)]; the cubic B-spline touches the integer bins
///   -1 ... Nc + 1, stored at array index bin + 1 (Nc + 3 bins per axis).
#pragma once

#include <Eigen/Core>

namespace mivs {

using Scalar = double;
using Vector6 = Eigen::Matrix<Scalar, 6, 1>;
using Matrix6 = Eigen::Matrix<Scalar, 6, 6>;
using RowVector6 = Eigen::Matrix<Scalar, 1, 6>;
using RowMatrixXd = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixXu8 = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
/// Per-pixel 6-vectors (one row per pixel), e.g. image Jacobians J_I_v.
using RowMatrixX6d = Eigen::Matrix<Scalar, Eigen::Dynamic, 6, Eigen::RowMajor>;

using ImageRef = Eigen::Ref<const RowMatrixXd>;
using MaskRef = Eigen::Ref<const RowMatrixXu8>;

/// Largest intensity of an input image, N_cI in [DM11, eq. (12)].
inline constexpr Scalar kMaxIntensity = 255.0;

/// Accepted ranges of the camera model (outside them 1/px or 1/Z lose all precision).
inline constexpr Scalar kMinFocal = 1e-6;   ///< px, py (pixels)
inline constexpr Scalar kMaxFocal = 1e9;
inline constexpr Scalar kMaxPrincipal = 1e9;  ///< |u0|, |v0| (pixels)
inline constexpr Scalar kMinDepth = 1e-6;   ///< Z (m)
inline constexpr Scalar kMaxDepth = 1e6;

/// Pinhole intrinsics: focal lengths in pixels and principal point [DM11, Sec. IV-A].
struct Intrinsics {
  Scalar px;  ///< focal length / pixel width
  Scalar py;  ///< focal length / pixel height
  Scalar u0;  ///< principal point, column
  Scalar v0;  ///< principal point, row
};

}  // namespace mivs
