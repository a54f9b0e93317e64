/// \file warped_mi.hpp
/// MI between a reference and many warps of one image, in one call: the global search
/// of GlobalMIServo (python/mivs/global_mi.py) scores thousands of candidate camera
/// poses this way, each as the homography it induces on the reference's plane.
///
/// For a candidate H (3x3, reference pixel -> image pixel) the warped image is
/// Iw(u, v) = I(H (u, v, 1)^T), bilinear, at every reference pixel whose image point
/// lies in front of the camera (third coordinate > 0) and inside [0, W - 1] x [0, H - 1];
/// the other pixels are left out. The MI is that of eq. (10) with the Parzen histogram
/// of eq. (13) over the pixels kept.
#pragma once

#include <vector>

#include "mivs/types.hpp"

namespace mivs {

using Matrix3 = Eigen::Matrix<Scalar, 3, 3, Eigen::RowMajor>;

/// One candidate's score.
struct WarpedScore {
  Scalar value = 0.0;              ///< MI over the pixels kept (0 when none)
  Scalar overlap = 0.0;            ///< fraction of the reference's pixels kept
  Scalar current_entropy = 0.0;    ///< H(Iw) over the pixels kept [eq. (6)]
  Scalar reference_entropy = 0.0;  ///< H(I*) over the pixels kept
};

/// Scores of every homography in `homographies` (one image, one reference; images in
/// [0, 255], checked once). Candidates are independent: the result of one does not
/// depend on the others, so scores(i) equals the call with homographies[i] alone.
std::vector<WarpedScore> warped_mutual_information(const ImageRef& image, const ImageRef& reference,
                                                   const std::vector<Matrix3>& homographies, int n_bins);

}  // namespace mivs
