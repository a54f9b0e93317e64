#include "mivs/warped_mi.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "mivs/bspline.hpp"
#include "mivs/histogram.hpp"
#include "mivs/validate.hpp"

namespace mivs {

namespace {

/// Bilinear sample of `image` at (x, y) in [0, W - 1] x [0, H - 1].
Scalar bilinear(const ImageRef& image, Scalar x, Scalar y) {
  const Eigen::Index w = image.cols(), h = image.rows();
  const Eigen::Index c = std::min(static_cast<Eigen::Index>(x), std::max<Eigen::Index>(w - 2, 0));
  const Eigen::Index r = std::min(static_cast<Eigen::Index>(y), std::max<Eigen::Index>(h - 2, 0));
  const Eigen::Index c1 = std::min(c + 1, w - 1), r1 = std::min(r + 1, h - 1);
  const Scalar a = x - c, b = y - r;
  const Scalar top = (1 - a) * image(r, c) + a * image(r, c1);
  const Scalar bottom = (1 - a) * image(r1, c) + a * image(r1, c1);
  return (1 - b) * top + b * bottom;
}

/// The reference's Parzen weights, computed once for all candidates.
struct ReferenceWeights {
  std::vector<int> first;
  std::vector<Weights4> weights;
};

WarpedScore score(const ImageRef& image, const ReferenceWeights& ref, Eigen::Index rows, Eigen::Index cols,
                  const Matrix3& H, int n_bins, JointHistogram& hist) {
  std::fill(hist.joint.begin(), hist.joint.end(), 0.0);
  const Scalar x_max = static_cast<Scalar>(image.cols() - 1), y_max = static_cast<Scalar>(image.rows() - 1);
  const Scalar scale = n_bins / kMaxIntensity;
  Eigen::Index kept = 0;
  for (Eigen::Index r = 0; r < rows; ++r) {
    for (Eigen::Index c = 0; c < cols; ++c) {
      const Scalar u = static_cast<Scalar>(c), v = static_cast<Scalar>(r);
      const Scalar z = H(2, 0) * u + H(2, 1) * v + H(2, 2);
      if (!(z > 0.0)) continue;
      const Scalar x = (H(0, 0) * u + H(0, 1) * v + H(0, 2)) / z;
      const Scalar y = (H(1, 0) * u + H(1, 1) * v + H(1, 2)) / z;
      if (!(x >= 0.0 && x <= x_max && y >= 0.0 && y <= y_max)) continue;
      const BinPosition b = bin_position(bilinear(image, x, y) * scale, n_bins);
      const Eigen::Index k = r * cols + c;
      hist.accumulate(b.first, parzen_weights(b.t), ref.first[k], ref.weights[k]);
      ++kept;
    }
  }
  WarpedScore s;
  s.overlap = static_cast<Scalar>(kept) / static_cast<Scalar>(rows * cols);
  if (kept > 0) {
    hist.normalise(static_cast<Scalar>(kept));
    s.value = mutual_information(hist);
    const Entropies e = entropies(hist);
    s.current_entropy = e.current;
    s.reference_entropy = e.reference;
  }
  return s;
}

}  // namespace

std::vector<WarpedScore> warped_mutual_information(const ImageRef& image, const ImageRef& reference,
                                                   const std::vector<Matrix3>& homographies, int n_bins) {
  if (n_bins < kMinBins || n_bins > kMaxBins) {
    throw std::invalid_argument("bins: expected an integer in [" + std::to_string(kMinBins) + ", " +
                                std::to_string(kMaxBins) + "], got " + std::to_string(n_bins));
  }
  if (image.size() == 0) throw std::invalid_argument("image: expected a non-empty image");
  if (reference.size() == 0) throw std::invalid_argument("reference: expected a non-empty image");
  check_intensities(image, "image");
  check_intensities(reference, "reference");
  for (std::size_t i = 0; i < homographies.size(); ++i) {
    if (!homographies[i].allFinite()) {
      throw std::invalid_argument("homographies: candidate " + std::to_string(i) + " is not finite");
    }
  }
  const Eigen::Index rows = reference.rows(), cols = reference.cols();
  ReferenceWeights ref;
  ref.first.resize(static_cast<std::size_t>(rows * cols));
  ref.weights.resize(static_cast<std::size_t>(rows * cols));
  const Scalar scale = n_bins / kMaxIntensity;
  for (Eigen::Index r = 0; r < rows; ++r) {
    for (Eigen::Index c = 0; c < cols; ++c) {
      const BinPosition b = bin_position(reference(r, c) * scale, n_bins);
      ref.first[r * cols + c] = b.first;
      ref.weights[r * cols + c] = parzen_weights(b.t);
    }
  }
  JointHistogram hist(n_bins);
  std::vector<WarpedScore> scores;
  scores.reserve(homographies.size());
  for (const Matrix3& H : homographies) scores.push_back(score(image, ref, rows, cols, H, n_bins, hist));
  return scores;
}

}  // namespace mivs
