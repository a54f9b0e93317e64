// The image models the chain rule runs on: arrays of derivatives, a camera.
// Internal to the kernel: included by cpp/src/mutual_information.cpp only.
#pragma once

#include "../jacobian_sum.hpp"
#include "common.hpp"
#include "mivs/mutual_information.hpp"
#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"

namespace mivs {
namespace {

/// Per-pixel derivatives given as arrays (one run of all N values).
struct ArraySource {
  ArraySource(const Eigen::Ref<const Eigen::VectorXd>& a, const Eigen::Ref<const RowMatrixX6d>& J,
              const RowMatrixXd* K)
      : a(a), J(J), K(K), all{{0, 0, static_cast<int>(a.size())}} {}

  const Eigen::Ref<const Eigen::VectorXd>& a;
  const Eigen::Ref<const RowMatrixX6d>& J;
  const RowMatrixXd* K;
  std::vector<PixelRun> all;

  static constexpr bool kRowGradient = false;

  /// Throws for the first value out of [0, 255] (mi_derivatives checks them before).
  void reject_values() const { check_intensities(a.transpose(), "image"); }

  Eigen::Index size() const { return a.size(); }
  const std::vector<PixelRun>& runs() const { return all; }
  const Scalar* values(const PixelRun& /*run*/) const { return a.data(); }
  void jacobian(const PixelRun& /*run*/, int /*c*/, Eigen::Index k, Scalar* out) const {
    for (int d = 0; d < 6; ++d) out[d] = J(k, d);
  }
  void add_second_order(const PixelRun& /*run*/, int /*c*/, Eigen::Index k, Scalar w, const Scalar* Jbar,
                        Scalar c2, Matrix6& h) const {
    add_outer_upper(h, w, Jbar);
    if (K == nullptr) return;
    const Eigen::Map<const Matrix6> Kk(K->row(k).data());  // symmetric: order irrelevant
    h.triangularView<Eigen::Upper>() += c2 * Kk;
  }
};

/// A camera over a fronto-parallel scene at constant depth: derivatives of
/// the intensity at a fixed pixel from the image's own gradients.
struct CameraSource {
  CameraSource(const ImageRef& image, const PixelSet& pixels, const Intrinsics& cam, Scalar inv_z,
               const std::vector<Scalar>& inv_depth, int n_bins)
      : image(image),
        img(image.data()),
        stride(image.outerStride()),
        pixels(pixels),
        cam(cam),
        inv_px(1.0 / cam.px),
        inv_py(1.0 / cam.py),
        inv_z(inv_z),
        inv_depth(inv_depth.empty() ? nullptr : inv_depth.data()),
        scale(n_bins / kMaxIntensity) {}

  const ImageRef& image;
  const Scalar* img;
  Eigen::Index stride;
  const PixelSet& pixels;
  const Intrinsics& cam;
  Scalar inv_px, inv_py, inv_z;
  const Scalar* inv_depth;  // per-pixel 1/Z, or nullptr for the constant inv_z
  Scalar scale;  // Nc / 255

  Scalar inv_z_of(Eigen::Index k) const { return inv_depth != nullptr ? inv_depth[k] : inv_z; }

  /// Throws for the first pixel out of [0, 255]: the passes check the set's pixels
  /// as they read them, MIKernel::check_image the others.
  void reject_values() const { check_intensities(image, "image"); }

  Eigen::Index size() const { return pixels.size(); }
  const std::vector<PixelRun>& runs() const { return pixels.runs(); }
  const Scalar* values(const PixelRun& run) const { return img + run.row * stride + run.col; }
  Scalar x_of(Scalar col) const { return (col - cam.u0) * inv_px; }
  Scalar y_of(Scalar row) const { return (row - cam.v0) * inv_py; }

  static constexpr bool kRowGradient = true;

  /// The sum of scores times dI/dv that add_scores adds to.
  JacobianSum jacobian_sum() const { return JacobianSum(cam, inv_z); }

  /// sum += the run's scores[c] dI/dv (scores[index[c]] with an index), in raw units;
  /// pixel k0 is the run's first.
  void add_scores(const PixelRun& run, Eigen::Index k0, const Scalar* scores, const int* index,
                  JacobianSum& sum) const {
    sum.add_run(img, stride, run.row, run.col, run.count, scores, index,
                inv_depth != nullptr ? inv_depth + k0 : nullptr);
  }

  void jacobian(const PixelRun& run, int c, Eigen::Index k, Scalar* out) const {
    const PixelGradient d = gradient_at(img, stride, run.row, run.col + c);
    image_jacobian(d.du * cam.px, d.dv * cam.py, x_of(run.col + c), y_of(run.row), inv_z_of(k), out);
  }

  /// h += w J^T J + c (Ix Gx + Iy Gy + L^T nabla^2 I L), the exact eq. (20)
  /// terms (with a depth map, Gx, Gy are those of a fronto-parallel plane at the
  /// pixel's depth: the surface slope's second-order terms are dropped). With J = -s (Ix, Iy) L (s = Nc/255) the first is L^T (w s^2 nabla I
  /// nabla I^T) L, so both quadratic forms share one L^T C L.
  void add_second_order(const PixelRun& run, int col, Eigen::Index k, Scalar w, const Scalar* /*Jbar*/,
                        Scalar c, Matrix6& h) const {
    const Eigen::Index r = run.row, cc = run.col + col;
    const PixelGradient d = gradient_at(img, stride, r, cc);
    const PixelHessian dd = hessian_at(img, stride, r, cc);
    const Scalar x = x_of(cc), y = y_of(r);
    const Scalar ix = d.du * cam.px, iy = d.dv * cam.py;
    const Scalar ws = w * scale * scale;
    // C = w s^2 nabla I nabla I^T + c nabla^2 I, in metric units
    const Scalar cxx = ws * ix * ix + c * dd.uu * cam.px * cam.px;
    const Scalar cxy = ws * ix * iy + c * dd.uv * cam.px * cam.py;
    const Scalar cyy = ws * iy * iy + c * dd.vv * cam.py * cam.py;
    const Scalar iz = inv_z_of(k);
    const PointInteraction L = point_interaction(x, y, iz);
    const RowVector6 ax = cxx * L.lx + cxy * L.ly;  // rows of C L
    const RowVector6 ay = cxy * L.lx + cyy * L.ly;
    for (int a = 0; a < 6; ++a) {
      for (int b = a; b < 6; ++b) h(a, b) += L.lx[a] * ax[b] + L.ly[a] * ay[b];
    }
    add_warp_hessian(x, y, iz, c * ix, c * iy, h);
  }
};

}  // namespace
}  // namespace mivs
