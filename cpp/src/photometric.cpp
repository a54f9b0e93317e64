#include "mivs/photometric.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"
#include "mivs/validate.hpp"

#include "jacobian_sum.hpp"

namespace mivs {

PhotometricKernel::PhotometricKernel(const ImageRef& reference,
                                     const std::optional<RowMatrixXu8>& mask,
                                     const Intrinsics& camera, Scalar depth, int border)
    : reference_(reference),
      pixels_(reference.rows(), reference.cols(), mask ? &*mask : nullptr, std::max(border, kBorder)),
      camera_(camera),
      depth_(depth) {
  check_depth(depth);
  check_intrinsics(camera);
  check_intensities(reference, "reference");
}

void PhotometricKernel::check_image(const ImageRef& image, const char* name) const {
  if (image.rows() != reference_.rows() || image.cols() != reference_.cols()) {
    throw std::invalid_argument(std::string(name) + ": shape differs from the reference's");
  }
  check_intensities(image, name);
}

Scalar PhotometricKernel::cost(const ImageRef& image) const {
  check_image(image, "image");
  Scalar c = 0.0;
  for_each_pixel(pixels_, [&](int r, int col) {
    const Scalar e = image(r, col) - reference_(r, col);
    c += e * e;
  });
  return c;
}

PhotometricTerms PhotometricKernel::terms(const ImageRef& image, bool with_normal) const {
  return compute_terms(image, reference_, with_normal);
}

PhotometricTerms PhotometricKernel::terms(const ImageRef& image, const ImageRef& interaction_image,
                                          bool with_normal) const {
  const bool same = interaction_image.data() == image.data() && interaction_image.rows() == image.rows() &&
                    interaction_image.cols() == image.cols() && interaction_image.outerStride() == image.outerStride();
  if (!same) check_image(interaction_image, "interaction_image");
  return compute_terms(image, interaction_image, with_normal);
}

PhotometricTerms PhotometricKernel::compute_terms(const ImageRef& image, const ImageRef& interaction_image,
                                                  bool with_normal) const {
  check_image(image, "image");
  PhotometricTerms t;
  const Scalar inv_z = 1.0 / depth_;
  const Scalar inv_px = 1.0 / camera_.px, inv_py = 1.0 / camera_.py;
  const Scalar* g = interaction_image.data();
  const Eigen::Index stride = interaction_image.outerStride();
  JacobianSum rhs_sum(camera_, inv_z);  // L_I^T e
  std::vector<Scalar> e;
  Scalar cost_lanes[kLanes] = {};  // partial sums of the cost (sum_lanes)
  for (const PixelRun& run : pixels_.runs()) {
    e.resize(static_cast<std::size_t>(run.count));
    const Scalar* cur = image.data() + run.row * image.outerStride() + run.col;
    const Scalar* ref = reference_.data() + run.row * reference_.outerStride() + run.col;
    Scalar* ep = e.data();
    int c = 0;
    for (; c + kLanes <= run.count; c += kLanes) {
      for (int l = 0; l < kLanes; ++l) {
        ep[c + l] = cur[c + l] - ref[c + l];
        cost_lanes[l] += ep[c + l] * ep[c + l];
      }
    }
    for (int l = 0; c < run.count; ++c, ++l) {
      ep[c] = cur[c] - ref[c];
      cost_lanes[l] += ep[c] * ep[c];
    }
    rhs_sum.add_run(g, stride, run.row, run.col, run.count, e.data(), nullptr, nullptr);
    if (!with_normal) continue;
    for (int c = 0; c < run.count; ++c) {
      const PixelGradient d = gradient_at(g, stride, run.row, run.col + c);
      Scalar L[6];  // L_I = -nabla I L_x
      image_jacobian(d.du * camera_.px, d.dv * camera_.py, (run.col + c - camera_.u0) * inv_px,
                     (run.row - camera_.v0) * inv_py, inv_z, L);
      for (int a = 0; a < 6; ++a) {
        for (int b = a; b < 6; ++b) t.normal(a, b) += L[a] * L[b];
      }
    }
  }
  t.cost = sum_lanes(cost_lanes);
  Scalar rhs[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  rhs_sum.finish(rhs);
  for (int a = 0; a < 6; ++a) t.rhs[a] = rhs[a];
  if (with_normal) t.normal.triangularView<Eigen::StrictlyLower>() = t.normal.transpose();
  return t;
}

}  // namespace mivs
