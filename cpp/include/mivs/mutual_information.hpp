/// \file mutual_information.hpp
/// Mutual information between a current and a reference image, its gradient
/// and Hessian with respect to the camera twist [DM11, Secs. III-IV].
///
/// Symbols (paper notation): Ibar = I Nc / 255 [eq. (12)]; p_ij, p_i, p_j the
/// Parzen probabilities [eq. (13)]; G_ij = log(p_ij / p_i); for pixel k,
/// s_k = sum_ij dphi_i(Ibar_k) phi_j(Ibar*_k) G_ij and
/// w_k = sum_ij d2phi_i(Ibar_k) phi_j(Ibar*_k) G_ij, with dphi, d2phi the
/// derivatives of phi(i - Ibar) with respect to Ibar; J_k = dIbar_k/dv and
/// K_k = d2Ibar_k/dv2.
///
/// Exact derivatives of eq. (10) (what this file computes):
///   L_MI = (1/N) sum_k s_k J_k                                      (cf. eq. 16)
///   H_MI = (1/N) sum_k (w_k J_k^T J_k + s_k K_k)
///        + sum_ij dp_ij^T dp_ij / p_ij - sum_i dp_i^T dp_i / p_i    (cf. eq. 17)
/// with dp_ij = (1/N) sum_k dphi_i(Ibar_k) phi_j(Ibar*_k) J_k and dp_i = sum_j dp_ij.
/// Eq. (17) as printed writes the last term as sum_ij dp_ij^T dp_ij / p_i and
/// the second-order weight as p_ij / p_i; both differ from the exact
/// derivative, which the finite-difference tests confirm.
/// The approximation of eq. (22) drops K_k and the w_k term:
///   H_approx = sum_ij dp_ij^T dp_ij (1/p_ij - 1/p_i)
/// (printed with p_I*; with either marginal it is positive semi-definite,
/// which is the Appendix's point).
#pragma once

#include <optional>
#include <string>

#include "mivs/histogram.hpp"
#include "mivs/pixel_set.hpp"
#include "mivs/types.hpp"

namespace mivs {

/// The reference's bins, computed once: for pixel k, the first touched bin and
/// where in it Ibar*_k falls.
struct ReferenceBins {
  ReferenceBins() = default;
  template <class ValueAt>
  ReferenceBins(Eigen::Index n, ValueAt value_at, int n_bins) : first(n), t(n) {
    const Scalar scale = n_bins / kMaxIntensity;
    for (Eigen::Index k = 0; k < n; ++k) set(static_cast<std::size_t>(k), value_at(k) * scale, n_bins);
  }
  /// The bins of image's pixels in the set's order (MIKernel: no copy of the image is kept).
  ReferenceBins(const ImageRef& image, const PixelSet& pixels, int n_bins);
  std::vector<int> first;
  /// Ibar*_k - first. The passes form the weights phi_j(Ibar*_k) =
  /// parzen_weights(t), or their Bernstein basis, as they go: 12 bytes per pixel
  /// stay in cache where the weights (32 or 64) would not.
  std::vector<Scalar> t;

  /// The pixels grouped by `first` (a stable counting sort, so row-major inside
  /// a group), for the gradient's scores and the grouped histogram pass: pixel k
  /// sits at place rank[k], the group of bin f is the places [group[f], group[f + 1]),
  /// and t_sorted[rank[k]] = t[k]. Empty until group_by_first() is called.
  std::vector<int> rank;
  std::vector<int> group;
  std::vector<Scalar> t_sorted;

  /// Fills rank, group and t_sorted.
  void group_by_first(int n_bins);

 private:
  /// Pixel k's first bin and t from its intensity times n_bins / kMaxIntensity.
  void set(std::size_t k, Scalar scaled, int n_bins) {
    const BinPosition b = bin_position(scaled, n_bins);
    first[k] = b.first;
    t[k] = b.t;
  }
};

/// Which Hessian to compute alongside the gradient.
enum class HessianKind {
  kNone,    ///< gradient only (the per-iteration work of eq. (21))
  kFull,    ///< exact Hessian, second-order image terms included (eqs. (17)-(20))
  kApprox,  ///< eq. (22): first-order terms only, positive semi-definite
};

/// Parses "none" | "full" | "approx"; throws std::invalid_argument otherwise.
HessianKind parse_hessian_kind(const std::string& name);

/// MI value and, when asked for, its derivatives with respect to the twist.
struct MIDerivatives {
  Scalar value = 0.0;
  Vector6 gradient = Vector6::Zero();  ///< dMI/dv, L_MI^T
  Matrix6 hessian = Matrix6::Zero();   ///< d2MI/dv2 (zero for HessianKind::kNone)
};

/// Chain rule for arbitrary per-pixel image derivatives.
///
/// image, reference: N intensities in [0, 255]; J_I_v: N x 6, dI_k/dv;
/// d2I_dv2: N x 36 (row-major 6x6 per pixel) or nullptr (taken as zero, exact
/// for an image that is linear in v). Used by the tests and by any caller
/// with its own image model.
MIDerivatives mi_derivatives(const Eigen::Ref<const Eigen::VectorXd>& image,
                             const Eigen::Ref<const Eigen::VectorXd>& reference,
                             const Eigen::Ref<const RowMatrixX6d>& J_I_v,
                             const RowMatrixXd* d2I_dv2, int n_bins, HessianKind kind);

/// MI of two images for a reference fixed at construction, with derivatives
/// for a camera over a scene of constant depth [DM11, Sec. IV-A].
///
/// The images given here are used as they are: the Gaussian prefilter of
/// Sec. III-B-2 is applied by the caller (python/mivs/mi.py). Immutable after
/// construction; every method is const and thread-safe. The value, the histogram
/// and the gradient-only derivatives keep a per-thread scratch buffer (8 bytes per
/// pixel of the largest kernel used on that thread) from call to call.
class MIKernel {
 public:
  /// reference: (H, W) in [0, 255]; mask: optional (H, W), non-zero = use;
  /// border: pixels left out at the edge (>= kBorder for derivatives);
  /// depth_map: optional (H, W) depth (m) of the scene seen at the desired pose,
  /// used per pixel instead of the constant `depth` (depth-aware MI, not the paper's).
  MIKernel(const ImageRef& reference, const std::optional<RowMatrixXu8>& mask,
           const Intrinsics& camera, Scalar depth, int n_bins, int border,
           const std::optional<RowMatrixXd>& depth_map = std::nullopt);

  /// MI(I, I*) over the kernel's pixels [eq. (10)].
  Scalar value(const ImageRef& image) const;

  /// MI with its gradient and the Hessian of the given kind.
  MIDerivatives derivatives(const ImageRef& image, HessianKind kind) const;

  /// Normalised joint histogram of (image, reference) [eq. (13)].
  JointHistogram histogram(const ImageRef& image) const;

  Eigen::Index pixel_count() const { return pixels_.size(); }
  int n_bins() const { return n_bins_; }
  Scalar depth() const { return depth_; }

 private:
  /// The shape, and the intensities of the pixels outside the set; the passes
  /// check those inside as they read them (joint_histogram).
  void check_image(const ImageRef& image) const;

  PixelSet pixels_;  ///< also the reference's shape (rows(), cols()), which images must have
  ReferenceBins bins_;
  std::vector<Scalar> inv_depth_;  ///< per-pixel 1/Z in pixel-set order, empty: constant depth
  Intrinsics camera_;
  Scalar depth_;
  int n_bins_;
  int border_;
};

/// The original hard-binned MI on 256 grey levels (Kronecker phi) [DM11, Sec. III-A];
/// intensities are rounded to the nearest level.
Scalar mutual_information_256(const ImageRef& image, const ImageRef& reference);

}  // namespace mivs
