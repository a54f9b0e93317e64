/// \file photometric.hpp
/// Photometric (SSD) visual servoing, the baseline of [CM11] used in [DM11, eq. (4)].
///
/// Symbols: e_k = I_k - I*_k; L_I,k = -nabla I L_x, the interaction row of the
/// intensity (the same J_I_v as mutual_information.hpp); the Gauss-Newton /
/// Levenberg-Marquardt normal equations use H = L_I^T L_I and L_I^T e, never
/// an N x 6 pseudo-inverse.
#pragma once

#include <optional>

#include "mivs/pixel_set.hpp"
#include "mivs/types.hpp"

namespace mivs {

/// Sums over the kernel's pixels.
struct PhotometricTerms {
  Scalar cost = 0.0;                   ///< sum_k e_k^2 [DM11, eq. (4)]
  Vector6 rhs = Vector6::Zero();       ///< L_I^T e
  Matrix6 normal = Matrix6::Zero();    ///< L_I^T L_I (zero unless asked for)
};

class PhotometricKernel {
 public:
  PhotometricKernel(const ImageRef& reference, const std::optional<RowMatrixXu8>& mask,
                    const Intrinsics& camera, Scalar depth, int border);

  /// SSD cost alone.
  Scalar cost(const ImageRef& image) const;

  /// Cost, L_I^T e and optionally L_I^T L_I, with L_I built from the gradients
  /// of `interaction_image` (the reference for the classical "desired" law,
  /// the current image for the "current" one).
  PhotometricTerms terms(const ImageRef& image, const ImageRef& interaction_image,
                         bool with_normal) const;

  /// The same with L_I from the reference's gradients (checked once, at construction).
  PhotometricTerms terms(const ImageRef& image, bool with_normal) const;

  const RowMatrixXd& reference() const { return reference_; }

 private:
  void check_image(const ImageRef& image, const char* name) const;
  /// Checks `image` (the caller checks `interaction_image`) and computes the terms.
  PhotometricTerms compute_terms(const ImageRef& image, const ImageRef& interaction_image, bool with_normal) const;

  RowMatrixXd reference_;
  PixelSet pixels_;
  Intrinsics camera_;
  Scalar depth_;
};

}  // namespace mivs
