#include "mivs/mutual_information.hpp"

#include <cmath>
#include <stdexcept>

#include "mivs/bspline.hpp"
#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"

namespace mivs {

namespace {

void check_bins(int n_bins) {
  if (n_bins < kMinBins || n_bins > kMaxBins) {
    throw std::invalid_argument("bins: expected an integer in [" + std::to_string(kMinBins) + ", " +
                                std::to_string(kMaxBins) + "], got " + std::to_string(n_bins));
  }
}

/// Adds c * u^T u to the upper triangle of h.
inline void add_outer_upper(Matrix6& h, Scalar c, const RowVector6& u) {
  for (int a = 0; a < 6; ++a) {
    const Scalar ca = c * u[a];
    for (int b = a; b < 6; ++b) h(a, b) += ca * u[b];
  }
}

inline void symmetrise_from_upper(Matrix6& h) {
  h.triangularView<Eigen::StrictlyLower>() = h.transpose();
}

/// The chain rule shared by every image model. `Source` provides, for the
/// pixel k < size(): image(k), reference(k) (raw intensities), jacobian(k)
/// (dI_k/dv, raw units) and add_second_order(k, c, h) (h += c d2I_k/dv2).
template <class Source>
MIDerivatives mi_chain(const Source& src, int n_bins, HessianKind kind, bool with_gradient) {
  const Scalar scale = n_bins / kMaxIntensity;  // eq. (12)
  const Eigen::Index n = src.size();
  MIDerivatives out;

  // Joint histogram, eq. (13).
  JointHistogram h(n_bins);
  for (Eigen::Index k = 0; k < n; ++k) {
    h.accumulate(bin_weights(src.image(k) * scale, n_bins),
                 bin_weights(src.reference(k) * scale, n_bins));
  }
  h.normalise(static_cast<Scalar>(n));
  out.value = mutual_information(h);
  if (!with_gradient) return out;

  const std::vector<Scalar> g = log_ratio_table(h);
  const bool with_hessian = kind != HessianKind::kNone;
  std::vector<RowVector6> dp(with_hessian ? h.joint.size() : 0, RowVector6::Zero());
  RowVector6 grad = RowVector6::Zero();
  Matrix6 second = Matrix6::Zero();  // sum_k (w_k J^T J + s_k K_k), upper triangle

  for (Eigen::Index k = 0; k < n; ++k) {
    const BinWeights wa = bin_weights(src.image(k) * scale, n_bins);
    const BinWeights wb = bin_weights(src.reference(k) * scale, n_bins);
    // s_k and w_k: the 4x4 bins this pixel touches, weighted by G_ij.
    Scalar s = 0.0;
    Scalar w = 0.0;
    for (int m = 0; m < 4; ++m) {
      const Scalar* row = &g[h.bin_index(wa.first + m, wb.first)];
      const Scalar gm = wb.w[0] * row[0] + wb.w[1] * row[1] + wb.w[2] * row[2] + wb.w[3] * row[3];
      s += wa.dw[m] * gm;
      w += wa.d2w[m] * gm;
    }
    const RowVector6 J = src.jacobian(k) * scale;  // dIbar_k/dv
    grad += s * J;                                 // eq. (16) with eq. (18)
    if (!with_hessian) continue;
    for (int m = 0; m < 4; ++m) {
      RowVector6* cell = &dp[h.bin_index(wa.first + m, wb.first)];
      for (int q = 0; q < 4; ++q) cell[q] += (wa.dw[m] * wb.w[q]) * J;
    }
    if (kind == HessianKind::kFull) {
      add_outer_upper(second, w, J);
      src.add_second_order(k, s * scale, second);
    }
  }

  const Scalar inv_n = 1.0 / static_cast<Scalar>(n);
  out.gradient = grad.transpose() * inv_n;
  if (!with_hessian) return out;

  // First-order terms: sum_ij dp^T dp / p_ij - sum_i dp_i^T dp_i / p_i (exact),
  // or sum_ij dp^T dp (1/p_ij - 1/p_i) for eq. (22).
  Matrix6 first = Matrix6::Zero();
  for (int i = 0; i < h.stride; ++i) {
    if (h.current[i] <= 0.0) continue;
    RowVector6 dpi = RowVector6::Zero();
    for (int j = 0; j < h.stride; ++j) {
      const int b = h.bin_index(i, j);
      if (h.joint[b] <= 0.0) continue;  // then dp_ij = 0 too (see log_ratio_table)
      const RowVector6 d = dp[b] * inv_n;
      const Scalar c = kind == HessianKind::kFull ? 1.0 / h.joint[b]
                                                  : 1.0 / h.joint[b] - 1.0 / h.current[i];
      add_outer_upper(first, c, d);
      dpi += d;
    }
    if (kind == HessianKind::kFull) add_outer_upper(first, -1.0 / h.current[i], dpi);
  }
  out.hessian = first + second * inv_n;
  symmetrise_from_upper(out.hessian);
  return out;
}

/// Per-pixel derivatives given as arrays.
struct ArraySource {
  const Eigen::Ref<const Eigen::VectorXd>& a;
  const Eigen::Ref<const Eigen::VectorXd>& b;
  const Eigen::Ref<const RowMatrixX6d>& J;
  const RowMatrixXd* K;

  Eigen::Index size() const { return a.size(); }
  Scalar image(Eigen::Index k) const { return a[k]; }
  Scalar reference(Eigen::Index k) const { return b[k]; }
  RowVector6 jacobian(Eigen::Index k) const { return J.row(k); }
  void add_second_order(Eigen::Index k, Scalar c, Matrix6& h) const {
    if (K == nullptr) return;
    const Eigen::Map<const Matrix6> Kk(K->row(k).data());  // symmetric: order irrelevant
    h.triangularView<Eigen::Upper>() += c * Kk;
  }
};

/// A camera over a fronto-parallel scene at constant depth: derivatives of
/// the intensity at a fixed pixel from the image's own gradients.
struct CameraSource {
  const RowMatrixXd& ref;
  const ImageRef& img;
  const std::vector<Pixel>& pixels;
  const Intrinsics& cam;
  Scalar inv_z;

  Eigen::Index size() const { return static_cast<Eigen::Index>(pixels.size()); }
  Scalar image(Eigen::Index k) const { return img(pixels[k].r, pixels[k].c); }
  Scalar reference(Eigen::Index k) const { return ref(pixels[k].r, pixels[k].c); }

  RowVector6 jacobian(Eigen::Index k) const {
    const Pixel p = pixels[k];
    const PixelGradient d = gradient_at(img.data(), img.outerStride(), p.r, p.c);
    return image_jacobian(d.du * cam.px, d.dv * cam.py, interaction(p));
  }

  /// h += c (Ix Gx + Iy Gy + L^T nabla^2 I L), the exact eq. (20) term.
  void add_second_order(Eigen::Index k, Scalar c, Matrix6& h) const {
    const Pixel p = pixels[k];
    const PixelGradient d = gradient_at(img.data(), img.outerStride(), p.r, p.c);
    const PixelHessian dd = hessian_at(img.data(), img.outerStride(), p.r, p.c);
    const PointInteraction L = interaction(p);
    const WarpHessian gw = warp_hessian(x_of(p), y_of(p), inv_z);
    const Scalar ix = d.du * cam.px, iy = d.dv * cam.py;
    const Scalar ixx = dd.uu * cam.px * cam.px, ixy = dd.uv * cam.px * cam.py,
                 iyy = dd.vv * cam.py * cam.py;
    const RowVector6 ax = ixx * L.lx + ixy * L.ly;  // rows of nabla^2 I L
    const RowVector6 ay = ixy * L.lx + iyy * L.ly;
    for (int a = 0; a < 6; ++a) {
      for (int b = a; b < 6; ++b) {
        h(a, b) += c * (ix * gw.gx(a, b) + iy * gw.gy(a, b) + L.lx[a] * ax[b] + L.ly[a] * ay[b]);
      }
    }
  }

  Scalar x_of(const Pixel& p) const { return (p.c - cam.u0) / cam.px; }
  Scalar y_of(const Pixel& p) const { return (p.r - cam.v0) / cam.py; }
  PointInteraction interaction(const Pixel& p) const {
    return point_interaction(x_of(p), y_of(p), inv_z);
  }
};

}  // namespace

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
  return mi_chain(ArraySource{image, reference, J_I_v, d2I_dv2}, n_bins, kind, true);
}

MIKernel::MIKernel(const ImageRef& reference, const std::optional<RowMatrixXu8>& mask,
                   const Intrinsics& camera, Scalar depth, int n_bins, int border)
    : reference_(reference),
      pixels_(reference.rows(), reference.cols(), mask ? &*mask : nullptr, border),
      camera_(camera),
      depth_(depth),
      n_bins_(n_bins),
      border_(border) {
  check_bins(n_bins);
  if (!(depth > 0.0) || !std::isfinite(depth)) {
    throw std::invalid_argument("depth: expected a finite value > 0, got " + std::to_string(depth));
  }
  if (!(camera.px > 0.0) || !(camera.py > 0.0) || !std::isfinite(camera.px) ||
      !std::isfinite(camera.py)) {
    throw std::invalid_argument("camera: focal lengths px, py must be finite and > 0");
  }
  if (!std::isfinite(camera.u0) || !std::isfinite(camera.v0)) {
    throw std::invalid_argument("camera: principal point u0, v0 must be finite");
  }
  if (border < 0) throw std::invalid_argument("border: must be >= 0");
}

void MIKernel::check_image(const ImageRef& image) const {
  if (image.rows() != reference_.rows() || image.cols() != reference_.cols()) {
    throw std::invalid_argument("image: shape (" + std::to_string(image.rows()) + ", " +
                                std::to_string(image.cols()) + ") differs from the reference's (" +
                                std::to_string(reference_.rows()) + ", " +
                                std::to_string(reference_.cols()) + ")");
  }
}

Scalar MIKernel::value(const ImageRef& image) const {
  check_image(image);
  const CameraSource src{reference_, image, pixels_.pixels(), camera_, 1.0 / depth_};
  return mi_chain(src, n_bins_, HessianKind::kNone, false).value;
}

MIDerivatives MIKernel::derivatives(const ImageRef& image, HessianKind kind) const {
  check_image(image);
  if (border_ < kBorder) {
    throw std::invalid_argument("border: derivatives need a border of at least " +
                                std::to_string(kBorder));
  }
  const CameraSource src{reference_, image, pixels_.pixels(), camera_, 1.0 / depth_};
  return mi_chain(src, n_bins_, kind, true);
}

JointHistogram MIKernel::histogram(const ImageRef& image) const {
  check_image(image);
  const Scalar scale = n_bins_ / kMaxIntensity;
  JointHistogram h(n_bins_);
  for (const Pixel& p : pixels_.pixels()) {
    h.accumulate(bin_weights(image(p.r, p.c) * scale, n_bins_),
                 bin_weights(reference_(p.r, p.c) * scale, n_bins_));
  }
  h.normalise(static_cast<Scalar>(pixels_.size()));
  return h;
}

Scalar mutual_information_256(const ImageRef& image, const ImageRef& reference) {
  if (image.rows() != reference.rows() || image.cols() != reference.cols()) {
    throw std::invalid_argument("reference: shape must equal the image shape");
  }
  if (image.size() == 0) throw std::invalid_argument("image: must not be empty");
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
