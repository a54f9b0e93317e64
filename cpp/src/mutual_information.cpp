#include "mivs/mutual_information.hpp"

#include <cmath>
#include <cstdint>
#include <optional>
#include <stdexcept>

#include "mivs/bspline.hpp"
#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"
#include "mivs/validate.hpp"

#include "mi/chain.hpp"
#include "mi/sources.hpp"

namespace mivs {

ReferenceBins::ReferenceBins(const ImageRef& image, const PixelSet& pixels, int n_bins)
    : first(static_cast<std::size_t>(pixels.size())), t(static_cast<std::size_t>(pixels.size())) {
  const Scalar scale = n_bins / kMaxIntensity;
  std::size_t k = 0;
  for_each_pixel(pixels, [&](int r, int c) { set(k++, image(r, c) * scale, n_bins); });
}

void ReferenceBins::group_by_first(int n_bins) {
  const auto n = static_cast<int>(first.size());
  group.assign(static_cast<std::size_t>(n_bins) + 1, 0);
  for (const int f : first) ++group[f + 1];
  for (int f = 0; f < n_bins; ++f) group[f + 1] += group[f];
  std::vector<int> next(group.begin(), group.end() - 1);
  rank.resize(first.size());
  t_sorted.resize(first.size());
  for (int k = 0; k < n; ++k) {
    const int p = next[first[k]]++;
    rank[k] = p;
    t_sorted[p] = t[k];
  }
}

HessianKind parse_hessian_kind(const std::string& name) {
  if (name == "none") return HessianKind::kNone;
  if (name == "full") return HessianKind::kFull;
  if (name == "approx") return HessianKind::kApprox;
  throw std::invalid_argument("kind: expected 'none', 'full' or 'approx', got '" + name + "'");
}

MIDerivatives mi_derivatives(const Eigen::Ref<const Eigen::VectorXd>& image,
                             const Eigen::Ref<const Eigen::VectorXd>& reference,
                             const Eigen::Ref<const RowMatrixX6d>& J_I_v,
                             const RowMatrixXd* d2I_dv2, int n_bins, HessianKind kind) {
  check_bins(n_bins);
  const Eigen::Index n = image.size();
  if (n == 0) throw std::invalid_argument("image: must not be empty");
  if (reference.size() != n) throw std::invalid_argument("reference: size must equal the image size");
  if (J_I_v.rows() != n) throw std::invalid_argument("J_I_v: expected one row per pixel");
  if (d2I_dv2 != nullptr && (d2I_dv2->rows() != n || d2I_dv2->cols() != 36)) {
    throw std::invalid_argument("d2I_dv2: expected shape (N, 36) or (N, 6, 6)");
  }
  check_intensities(image.transpose(), "image");
  check_intensities(reference.transpose(), "reference");
  if (!J_I_v.allFinite()) throw std::invalid_argument("J_I_v: contains NaN or inf");
  if (d2I_dv2 != nullptr && !d2I_dv2->allFinite()) throw std::invalid_argument("d2I_dv2: contains NaN or inf");
  const ReferenceBins bins(n, [&](Eigen::Index k) { return reference[k]; }, n_bins);
  return mi_chain(ArraySource(image, J_I_v, d2I_dv2), bins, n_bins, kind, true);
}

MIKernel::MIKernel(const ImageRef& reference, const std::optional<RowMatrixXu8>& mask,
                   const Intrinsics& camera, Scalar depth, int n_bins, int border,
                   const std::optional<RowMatrixXd>& depth_map)
    : pixels_(reference.rows(), reference.cols(), mask ? &*mask : nullptr, border),
      camera_(camera),
      depth_(depth),
      n_bins_(n_bins),
      border_(border) {
  check_bins(n_bins);
  check_depth(depth);
  check_intrinsics(camera);
  check_intensities(reference, "reference");
  if (border < 0) throw std::invalid_argument("border: must be >= 0");
  bins_ = ReferenceBins(reference, pixels_, n_bins);
  if (n_bins <= kMaxPairBins) bins_.group_by_first(n_bins);  // the per-pair scores, the grouped histogram
  if (depth_map) {
    if (depth_map->rows() != reference.rows() || depth_map->cols() != reference.cols()) {
      throw std::invalid_argument("depth: a depth map must have the reference's shape");
    }
    inv_depth_.reserve(static_cast<std::size_t>(pixels_.size()));
    for_each_pixel(pixels_, [&](int r, int c) {
      const Scalar z = (*depth_map)(r, c);
      check_depth(z);
      inv_depth_.push_back(1.0 / z);
    });
  }
}

void MIKernel::check_image(const ImageRef& image) const {
  if (image.rows() != pixels_.rows() || image.cols() != pixels_.cols()) {
    throw std::invalid_argument("image: shape (" + std::to_string(image.rows()) + ", " +
                                std::to_string(image.cols()) + ") differs from the reference's (" +
                                std::to_string(pixels_.rows()) + ", " + std::to_string(pixels_.cols()) + ")");
  }
  check_intensities_outside(image, pixels_, "image");  // the passes check the others (joint_histogram)
}

Scalar MIKernel::value(const ImageRef& image) const {
  check_image(image);
  const CameraSource src(image, pixels_, camera_, 1.0 / depth_, inv_depth_, n_bins_);
  return mi_chain(src, bins_, n_bins_, HessianKind::kNone, false).value;
}

MIDerivatives MIKernel::derivatives(const ImageRef& image, HessianKind kind) const {
  check_image(image);
  if (border_ < kBorder) {
    throw std::invalid_argument("border: derivatives need a border of at least " +
                                std::to_string(kBorder));
  }
  const CameraSource src(image, pixels_, camera_, 1.0 / depth_, inv_depth_, n_bins_);
  return mi_chain(src, bins_, n_bins_, kind, true);
}

JointHistogram MIKernel::histogram(const ImageRef& image) const {
  check_image(image);
  const CameraSource src(image, pixels_, camera_, 1.0 / depth_, inv_depth_, n_bins_);
  const bool by_groups = histogram_by_groups(bins_, n_bins_);  // the pass of value(), gradient-only derivatives()
  return joint_histogram(src, bins_, n_bins_, by_groups ? scratch(static_cast<std::size_t>(src.size())) : nullptr);
}

Scalar mutual_information_256(const ImageRef& image, const ImageRef& reference) {
  if (image.rows() != reference.rows() || image.cols() != reference.cols()) {
    throw std::invalid_argument("reference: shape must equal the image shape");
  }
  if (image.size() == 0) throw std::invalid_argument("image: must not be empty");
  check_intensities(image, "image");
  check_intensities(reference, "reference");
  constexpr int kLevels = 256;
  auto level = [](Scalar v) {
    return static_cast<int>(std::lround(std::clamp(v, Scalar{0}, kMaxIntensity)));
  };
  // Integer counts keep p_ij = p_i p_j exact when it holds (e.g. a constant image).
  std::vector<std::int64_t> joint(kLevels * kLevels, 0), ca(kLevels, 0), cb(kLevels, 0);
  for (Eigen::Index r = 0; r < image.rows(); ++r) {
    for (Eigen::Index c = 0; c < image.cols(); ++c) {
      const int i = level(image(r, c)), j = level(reference(r, c));
      ++joint[i * kLevels + j];
      ++ca[i];
      ++cb[j];
    }
  }
  const Scalar n = static_cast<Scalar>(image.size());
  Scalar mi = 0.0;
  for (int i = 0; i < kLevels; ++i) {
    for (int j = 0; j < kLevels; ++j) {
      const Scalar c = static_cast<Scalar>(joint[i * kLevels + j]);
      // p log(p / (p_i p_j)) with p = c / n, p_i = ca / n, p_j = cb / n
      if (c > 0) mi += c / n * std::log(c * n / (static_cast<Scalar>(ca[i]) * cb[j]));
    }
  }
  return mi;
}

}  // namespace mivs
