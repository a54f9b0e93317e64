#include "mivs/mutual_information.hpp"

#include <cmath>
#include <stdexcept>

#include "mivs/bspline.hpp"
#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"
#include "mivs/validate.hpp"

namespace mivs {

namespace {

void check_bins(int n_bins) {
  if (n_bins < kMinBins || n_bins > kMaxBins) {
    throw std::invalid_argument("bins: expected an integer in [" + std::to_string(kMinBins) + ", " +
                                std::to_string(kMaxBins) + "], got " + std::to_string(n_bins));
  }
}

/// Adds c * u^T u to the upper triangle of h.
template <class Vec>
inline void add_outer_upper(Matrix6& h, Scalar c, const Vec& u) {
  for (int a = 0; a < 6; ++a) {
    const Scalar ca = c * u[a];
    for (int b = a; b < 6; ++b) h(a, b) += ca * u[b];
  }
}

inline void symmetrise_from_upper(Matrix6& h) {
  h.triangularView<Eigen::StrictlyLower>() = h.transpose();
}

/// The chain rule shared by every image model. `Source` provides, for the
/// pixel k < size(): image(k) (raw intensity), the reference's precomputed
/// bins `bins` (ReferenceBins), jacobian(k, out) (dI_k/dv, raw units, into a
/// plain array: Eigen temporaries in this loop cost store-forwarding stalls) and
/// add_second_order(k, w, J, c, h) (h += w J^T J + c d2I_k/dv2, upper triangle,
/// J = dIbar_k/dv).
template <class Source>
MIDerivatives mi_chain(const Source& src, const ReferenceBins& bins, int n_bins, HessianKind kind,
                       bool with_gradient) {
  const Scalar scale = n_bins / kMaxIntensity;  // eq. (12)
  const Eigen::Index n = src.size();
  MIDerivatives out;

  // Joint histogram, eq. (13).
  JointHistogram h(n_bins);
  for (Eigen::Index k = 0; k < n; ++k) {
    const BinPosition a = bin_position(src.image(k) * scale, n_bins);
    h.accumulate(a.first, parzen_weights(a.t), bins.first[k], bins.w[k]);
  }
  h.normalise(static_cast<Scalar>(n));
  out.value = mutual_information(h);
  if (!with_gradient) return out;

  const std::vector<Scalar> g = log_ratio_table(h);
  const bool with_hessian = kind != HessianKind::kNone;
  const bool full = kind == HessianKind::kFull;
  std::vector<RowVector6> dp(with_hessian ? h.joint.size() : 0, RowVector6::Zero());
  Scalar grad[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  Matrix6 second = Matrix6::Zero();  // sum_k (w_k J^T J + s_k K_k), upper triangle

  for (Eigen::Index k = 0; k < n; ++k) {
    const BinPosition a = bin_position(src.image(k) * scale, n_bins);
    const Weights4 dwa = parzen_weights_d1(a.t);
    const Weights4& wb = bins.w[k];
    const int fb = bins.first[k];
    // s_k = dphi(Ibar_k)^T G_block phi(Ibar*_k) over the 4x4 bins the pixel touches.
    const JointHistogram::ConstBlock gb(&g[h.bin_index(a.first, fb)], Eigen::OuterStride<>(h.stride));
    const Eigen::Matrix<Scalar, 1, 4> dwa_g = dwa.matrix().transpose() * gb;
    const Scalar s = dwa_g.dot(wb.matrix().transpose());
    Scalar J[6];
    src.jacobian(k, J);  // dI_k/dv; dIbar_k/dv = scale J
    for (int d = 0; d < 6; ++d) grad[d] += s * J[d];  // eq. (16) with eqs. (18), (19)
    if (!with_hessian) continue;
    for (int d = 0; d < 6; ++d) J[d] *= scale;
    for (int m = 0; m < 4; ++m) {
      RowVector6* cell = &dp[h.bin_index(a.first + m, fb)];
      for (int q = 0; q < 4; ++q) {
        const Scalar c = dwa[m] * wb[q];
        for (int d = 0; d < 6; ++d) cell[q][d] += c * J[d];
      }
    }
    if (full) {
      const Weights4 d2wa = parzen_weights_d2(a.t);
      const Scalar w = d2wa.matrix().dot(gb * wb.matrix());
      src.add_second_order(k, w, J, s * scale, second);
    }
  }

  const Scalar inv_n = 1.0 / static_cast<Scalar>(n);
  for (int d = 0; d < 6; ++d) out.gradient[d] = grad[d] * scale * inv_n;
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
      const Scalar c = full ? 1.0 / h.joint[b] : 1.0 / h.joint[b] - 1.0 / h.current[i];
      add_outer_upper(first, c, d);
      dpi += d;
    }
    if (full) add_outer_upper(first, -1.0 / h.current[i], dpi);
  }
  out.hessian = first + second * inv_n;
  symmetrise_from_upper(out.hessian);
  return out;
}

/// Per-pixel derivatives given as arrays.
struct ArraySource {
  const Eigen::Ref<const Eigen::VectorXd>& a;
  const Eigen::Ref<const RowMatrixX6d>& J;
  const RowMatrixXd* K;

  Eigen::Index size() const { return a.size(); }
  Scalar image(Eigen::Index k) const { return a[k]; }
  void jacobian(Eigen::Index k, Scalar* out) const {
    for (int d = 0; d < 6; ++d) out[d] = J(k, d);
  }
  void add_second_order(Eigen::Index k, Scalar w, const Scalar* Jbar, Scalar c, Matrix6& h) const {
    add_outer_upper(h, w, Jbar);
    if (K == nullptr) return;
    const Eigen::Map<const Matrix6> Kk(K->row(k).data());  // symmetric: order irrelevant
    h.triangularView<Eigen::Upper>() += c * Kk;
  }
};

/// A camera over a fronto-parallel scene at constant depth: derivatives of
/// the intensity at a fixed pixel from the image's own gradients.
struct CameraSource {
  CameraSource(const ImageRef& image, const std::vector<Pixel>& pixels, const Intrinsics& cam,
               Scalar inv_z, const std::vector<Scalar>& inv_depth, int n_bins)
      : img(image.data()),
        stride(image.outerStride()),
        pixels(pixels),
        cam(cam),
        inv_px(1.0 / cam.px),
        inv_py(1.0 / cam.py),
        inv_z(inv_z),
        inv_depth(inv_depth.empty() ? nullptr : inv_depth.data()),
        scale(n_bins / kMaxIntensity) {}

  const Scalar* img;
  Eigen::Index stride;
  const std::vector<Pixel>& pixels;
  const Intrinsics& cam;
  Scalar inv_px, inv_py, inv_z;
  const Scalar* inv_depth;  // per-pixel 1/Z, or nullptr for the constant inv_z
  Scalar scale;  // Nc / 255

  Scalar inv_z_of(Eigen::Index k) const { return inv_depth != nullptr ? inv_depth[k] : inv_z; }

  Eigen::Index size() const { return static_cast<Eigen::Index>(pixels.size()); }
  Scalar image(Eigen::Index k) const { return img[pixels[k].r * stride + pixels[k].c]; }
  Scalar x_of(const Pixel& p) const { return (p.c - cam.u0) * inv_px; }
  Scalar y_of(const Pixel& p) const { return (p.r - cam.v0) * inv_py; }

  void jacobian(Eigen::Index k, Scalar* out) const {
    const Pixel p = pixels[k];
    const PixelGradient d = gradient_at(img, stride, p.r, p.c);
    image_jacobian(d.du * cam.px, d.dv * cam.py, x_of(p), y_of(p), inv_z_of(k), out);
  }

  /// h += w J^T J + c (Ix Gx + Iy Gy + L^T nabla^2 I L), the exact eq. (20)
  /// terms (with a depth map, Gx, Gy are those of a fronto-parallel plane at the
  /// pixel's depth: the surface slope's second-order terms are dropped). With J = -s (Ix, Iy) L (s = Nc/255) the first is L^T (w s^2 nabla I
  /// nabla I^T) L, so both quadratic forms share one L^T C L.
  void add_second_order(Eigen::Index k, Scalar w, const Scalar* /*Jbar*/, Scalar c,
                        Matrix6& h) const {
    const Pixel p = pixels[k];
    const PixelGradient d = gradient_at(img, stride, p.r, p.c);
    const PixelHessian dd = hessian_at(img, stride, p.r, p.c);
    const Scalar x = x_of(p), y = y_of(p);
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
  return mi_chain(ArraySource{image, J_I_v, d2I_dv2}, bins, n_bins, kind, true);
}

MIKernel::MIKernel(const ImageRef& reference, const std::optional<RowMatrixXu8>& mask,
                   const Intrinsics& camera, Scalar depth, int n_bins, int border,
                   const std::optional<RowMatrixXd>& depth_map)
    : reference_(reference),
      pixels_(reference.rows(), reference.cols(), mask ? &*mask : nullptr, border),
      camera_(camera),
      depth_(depth),
      n_bins_(n_bins),
      border_(border) {
  check_bins(n_bins);
  check_depth(depth);
  check_intrinsics(camera);
  check_intensities(reference, "reference");
  if (border < 0) throw std::invalid_argument("border: must be >= 0");
  const std::vector<Pixel>& px = pixels_.pixels();
  bins_ = ReferenceBins(pixels_.size(), [&](Eigen::Index k) { return reference_(px[k].r, px[k].c); },
                        n_bins);
  if (depth_map) {
    if (depth_map->rows() != reference.rows() || depth_map->cols() != reference.cols()) {
      throw std::invalid_argument("depth: a depth map must have the reference's shape");
    }
    inv_depth_.reserve(px.size());
    for (const Pixel& p : px) {
      const Scalar z = (*depth_map)(p.r, p.c);
      check_depth(z);
      inv_depth_.push_back(1.0 / z);
    }
  }
}

void MIKernel::check_image(const ImageRef& image) const {
  if (image.rows() != reference_.rows() || image.cols() != reference_.cols()) {
    throw std::invalid_argument("image: shape (" + std::to_string(image.rows()) + ", " +
                                std::to_string(image.cols()) + ") differs from the reference's (" +
                                std::to_string(reference_.rows()) + ", " +
                                std::to_string(reference_.cols()) + ")");
  }
  check_intensities(image, "image");
}

Scalar MIKernel::value(const ImageRef& image) const {
  check_image(image);
  const CameraSource src(image, pixels_.pixels(), camera_, 1.0 / depth_, inv_depth_, n_bins_);
  return mi_chain(src, bins_, n_bins_, HessianKind::kNone, false).value;
}

MIDerivatives MIKernel::derivatives(const ImageRef& image, HessianKind kind) const {
  check_image(image);
  if (border_ < kBorder) {
    throw std::invalid_argument("border: derivatives need a border of at least " +
                                std::to_string(kBorder));
  }
  const CameraSource src(image, pixels_.pixels(), camera_, 1.0 / depth_, inv_depth_, n_bins_);
  return mi_chain(src, bins_, n_bins_, kind, true);
}

JointHistogram MIKernel::histogram(const ImageRef& image) const {
  check_image(image);
  const Scalar scale = n_bins_ / kMaxIntensity;
  JointHistogram h(n_bins_);
  const std::vector<Pixel>& px = pixels_.pixels();
  for (std::size_t k = 0; k < px.size(); ++k) {
    const BinPosition a = bin_position(image(px[k].r, px[k].c) * scale, n_bins_);
    h.accumulate(a.first, parzen_weights(a.t), bins_.first[k], bins_.w[k]);
  }
  h.normalise(static_cast<Scalar>(pixels_.size()));
  return h;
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
