// Histograms, MI and its derivatives in C++ (the Python suite has the oracle and
// the rendered-image tests; these also run under the sanitizers).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <stdexcept>
#include <utility>

#include <Eigen/Eigenvalues>

#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"
#include "mivs/mutual_information.hpp"
#include "mivs/photometric.hpp"

namespace {

using mivs::RowMatrixXd;

RowMatrixXd textured(int rows, int cols, double phase) {
  RowMatrixXd img(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      img(r, c) = 127.5 + 60.0 * std::sin(0.31 * c + phase) * std::cos(0.23 * r) + 40.0 * std::sin(0.11 * (r + c));
    }
  }
  return img;
}

struct LinearModel {
  Eigen::VectorXd a0, b;
  mivs::RowMatrixX6d J;
};

// Inputs drawn from a fixed-seed engine; outputs are never frozen (see STYLE.md).
LinearModel linear_model(int n) {
  std::mt19937_64 gen(42);
  std::uniform_real_distribution<double> u(40.0, 215.0);
  std::normal_distribution<double> g(0.0, 1.0);
  LinearModel m{Eigen::VectorXd(n), Eigen::VectorXd(n), mivs::RowMatrixX6d(n, 6)};
  for (int k = 0; k < n; ++k) {
    m.a0[k] = u(gen);
    m.b[k] = std::clamp(0.8 * m.a0[k] + 25.0 * g(gen), 0.0, 255.0);
    for (int d = 0; d < 6; ++d) m.J(k, d) = 30.0 * g(gen);
  }
  return m;
}

mivs::MIDerivatives at(const LinearModel& m, const mivs::Vector6& v, mivs::HessianKind kind) {
  const Eigen::VectorXd a = m.a0 + m.J * v;
  return mivs::mi_derivatives(a, m.b, m.J, nullptr, 8, kind);
}

TEST(Histogram, SumsToOneWithMatchingMarginals) {
  const RowMatrixXd ref = textured(20, 30, 0.0), img = textured(20, 30, 0.7);
  const mivs::MIKernel k(ref, std::nullopt, {1.0, 1.0, 0.0, 0.0}, 1.0, 8, 0);
  const mivs::JointHistogram h = k.histogram(img);
  double total = 0.0;
  for (double p : h.joint) total += p;
  EXPECT_NEAR(total, 1.0, 1e-14);
  for (int i = 0; i < h.stride; ++i) {
    double row = 0.0;
    for (int j = 0; j < h.stride; ++j) row += h.joint[h.bin_index(i, j)];
    EXPECT_NEAR(row, h.current[i], 1e-15);
  }
}

// eq. (13) pixel by pixel, for the pixels of a kernel with this border and mask.
mivs::JointHistogram histogram_by_definition(const RowMatrixXd& img, const RowMatrixXd& ref, int bins, int border,
                                             const mivs::RowMatrixXu8* mask) {
  mivs::JointHistogram h(bins);
  const double scale = bins / 255.0;
  int count = 0;
  for (int r = border; r < img.rows() - border; ++r) {
    for (int c = border; c < img.cols() - border; ++c) {
      if (mask != nullptr && (*mask)(r, c) == 0) continue;
      const mivs::BinPosition a = mivs::bin_position(img(r, c) * scale, bins);
      const mivs::BinPosition b = mivs::bin_position(ref(r, c) * scale, bins);
      h.accumulate(a.first, mivs::parzen_weights(a.t), b.first, mivs::parzen_weights(b.t));
      ++count;
    }
  }
  h.normalise(count);
  return h;
}

// Up to 8 bins, AVX-512 builds take the pixels in the reference's grouped order and sum
// the most frequent bins of each chunk in registers, the others pixel by pixel: the same
// histogram, for groups of many chunks, for an image whose pixels spread over all bins
// (most of them left to the per-pixel sums), for intensities on the bin edges (0, 255,
// multiples of 255 / Nc), with a mask, and on both sides of 8 bins.
TEST(Histogram, KernelPassesMatchTheDefinition) {
  const int rows = 150, cols = 200;
  const RowMatrixXd ref = textured(rows, cols, 0.2);
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> any(0.0, 255.0);
  std::uniform_int_distribution<int> level(0, 8);
  RowMatrixXd noisy(rows, cols), edges(rows, cols);
  mivs::RowMatrixXu8 mask(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      noisy(r, c) = any(gen);
      edges(r, c) = level(gen) * 255.0 / 8.0;
      mask(r, c) = (r / 7 + c / 5) % 3 != 0;
    }
  }
  const RowMatrixXd smooth = textured(rows, cols, 0.5);
  const mivs::Intrinsics cam{150.0, 150.0, 99.5, 74.5};
  for (const int bins : {4, 5, 8, 9}) {
    const std::pair<const char*, const RowMatrixXd*> images[] = {{"smooth", &smooth}, {"noisy", &noisy}, {"edges", &edges}};
    for (const auto& [name, img] : images) {
      for (const bool masked : {false, true}) {
        const mivs::MIKernel k(ref, masked ? std::optional<mivs::RowMatrixXu8>(mask) : std::nullopt, cam, 1.0, bins, 2);
        const mivs::JointHistogram h = k.histogram(*img);
        const mivs::JointHistogram e = histogram_by_definition(*img, ref, bins, 2, masked ? &mask : nullptr);
        // the histogram sums to 1; 1.8e-15 seen (the register sums' power moments give up
        // the per-bin relative accuracy of all-positive sums, not the absolute one)
        double worst = 0.0;
        for (std::size_t b = 0; b < h.joint.size(); ++b) worst = std::max(worst, std::abs(h.joint[b] - e.joint[b]));
        EXPECT_LT(worst, 1e-14) << bins << " bins, " << name << " image, masked " << masked;
        EXPECT_NEAR(k.value(*img), mivs::mutual_information(e), 1e-13);
      }
    }
  }
}

TEST(MutualInformation, SymmetricNonNegativeAndZeroForAConstantImage) {
  const RowMatrixXd a = textured(24, 32, 0.0), b = textured(24, 32, 1.3);
  const mivs::Intrinsics cam{1.0, 1.0, 0.0, 0.0};
  const double ab = mivs::MIKernel(b, std::nullopt, cam, 1.0, 8, 0).value(a);
  const double ba = mivs::MIKernel(a, std::nullopt, cam, 1.0, 8, 0).value(b);
  EXPECT_NEAR(ab, ba, 1e-12);
  EXPECT_GT(ab, 0.0);
  const RowMatrixXd flat = RowMatrixXd::Constant(24, 32, 99.0);
  EXPECT_NEAR(mivs::MIKernel(b, std::nullopt, cam, 1.0, 8, 0).value(flat), 0.0, 1e-14);
}

TEST(MutualInformation, HardBinnedMiOfAnImageWithItselfIsItsEntropy) {
  RowMatrixXd a(4, 4);
  a << 0, 0, 0, 0, 10, 10, 10, 10, 20, 20, 20, 20, 20, 20, 20, 20;  // p = 1/4, 1/4, 1/2
  EXPECT_NEAR(mivs::mutual_information_256(a, a), 1.5 * std::log(2.0), 1e-14);
}

TEST(MutualInformation, DerivativesOfALinearImageModelMatchFiniteDifferences) {
  const LinearModel m = linear_model(300);
  mivs::Vector6 v0;
  v0 << 0.02, -0.01, 0.03, 0.01, -0.02, 0.015;
  const mivs::MIDerivatives d = at(m, v0, mivs::HessianKind::kFull);
  const double h = 1e-5;
  mivs::Vector6 fd_g;
  mivs::Matrix6 fd_h;
  for (int i = 0; i < 6; ++i) {
    const mivs::Vector6 e = mivs::Vector6::Unit(i) * h;
    const mivs::MIDerivatives p = at(m, v0 + e, mivs::HessianKind::kNone);
    const mivs::MIDerivatives q = at(m, v0 - e, mivs::HessianKind::kNone);
    fd_g[i] = (p.value - q.value) / (2 * h);
    fd_h.col(i) = (p.gradient - q.gradient) / (2 * h);
  }
  EXPECT_LT((d.gradient - fd_g).norm() / fd_g.norm(), 1e-6);
  EXPECT_LT((d.hessian - fd_h).norm() / fd_h.norm(), 1e-5);
  EXPECT_LT((d.hessian - d.hessian.transpose()).norm(), 1e-12 * d.hessian.norm());
}

TEST(MutualInformation, Eq22IsPositiveSemiDefinite) {
  const LinearModel m = linear_model(200);
  const mivs::MIDerivatives d = at(m, mivs::Vector6::Zero(), mivs::HessianKind::kApprox);
  const Eigen::SelfAdjointEigenSolver<mivs::Matrix6> eig(d.hessian);
  EXPECT_GT(eig.eigenvalues().minCoeff(), -1e-12 * eig.eigenvalues().maxCoeff());
}

// The camera kernel's image model written out per pixel (image_gradient.hpp,
// interaction.hpp) for the generic chain rule mi_derivatives: J = dI/dv and
// K = Ix Gx + Iy Gy + L^T nabla^2 I L (row-major 6x6) at every pixel in the border.
struct PixelModel {
  Eigen::VectorXd a, b;
  mivs::RowMatrixX6d J;
  RowMatrixXd K;
};

PixelModel pixel_model(const RowMatrixXd& img, const RowMatrixXd& ref, const mivs::Intrinsics& cam, double z,
                       int border) {
  const int rows = static_cast<int>(img.rows()), cols = static_cast<int>(img.cols());
  const int n = (rows - 2 * border) * (cols - 2 * border);
  PixelModel m{Eigen::VectorXd(n), Eigen::VectorXd(n), mivs::RowMatrixX6d(n, 6), RowMatrixXd(n, 36)};
  int k = 0;
  for (int r = border; r < rows - border; ++r) {
    for (int c = border; c < cols - border; ++c, ++k) {
      const mivs::PixelGradient d = mivs::gradient_at(img.data(), cols, r, c);
      const mivs::PixelHessian dd = mivs::hessian_at(img.data(), cols, r, c);
      const double x = (c - cam.u0) / cam.px, y = (r - cam.v0) / cam.py;
      const double ix = d.du * cam.px, iy = d.dv * cam.py;
      double J[6];
      mivs::image_jacobian(ix, iy, x, y, 1.0 / z, J);
      const mivs::PointInteraction L = mivs::point_interaction(x, y, 1.0 / z);
      const mivs::WarpHessian w = mivs::warp_hessian(x, y, 1.0 / z);
      Eigen::Matrix2d hess;
      hess << dd.uu * cam.px * cam.px, dd.uv * cam.px * cam.py, dd.uv * cam.px * cam.py, dd.vv * cam.py * cam.py;
      Eigen::Matrix<double, 2, 6> l;
      l << L.lx, L.ly;
      const mivs::Matrix6 K = ix * w.gx + iy * w.gy + l.transpose() * hess * l;
      m.a[k] = img(r, c);
      m.b[k] = ref(r, c);
      for (int e = 0; e < 6; ++e) m.J(k, e) = J[e];
      for (int e = 0; e < 36; ++e) m.K(k, e) = K(e / 6, e % 6);
    }
  }
  return m;
}

// MIKernel sums its Hessians run by run in the Bernstein form (CameraRowHessian);
// mi_derivatives pixel by pixel from given derivatives: the same sums.
TEST(MutualInformation, CameraKernelMatchesTheGenericChainRule) {
  const RowMatrixXd ref = textured(40, 56, 0.2), img = textured(40, 56, 0.35);
  const mivs::Intrinsics cam{50.0, 52.0, 27.3, 19.6};
  const PixelModel m = pixel_model(img, ref, cam, 0.9, 3);
  // per-pair histograms with the gradient's scores from one-register tables (4, 8),
  // two-register tables (12, 16) and per-pixel tables (24, 32); the direct histogram (48)
  for (const int bins : {4, 8, 12, 16, 24, 32, 48}) {
    const mivs::MIKernel k(ref, std::nullopt, cam, 0.9, bins, 3);
    for (const auto kind : {mivs::HessianKind::kNone, mivs::HessianKind::kFull, mivs::HessianKind::kApprox}) {
      const mivs::MIDerivatives d = k.derivatives(img, kind);
      const mivs::MIDerivatives e = mivs::mi_derivatives(m.a, m.b, m.J, &m.K, bins, kind);
      EXPECT_NEAR(d.value, e.value, 1e-12 * e.value);
      EXPECT_LT((d.gradient - e.gradient).norm(), 1e-11 * e.gradient.norm());
      if (kind != mivs::HessianKind::kNone) {
        EXPECT_LT((d.hessian - e.hessian).norm(), 1e-11 * e.hessian.norm());
      }
    }
  }
}

// Rows of every length from 1 to 17 pixels: every size of the last, partial vector of a row
// (masked in the scatter into the grouped order and in JacobianSum), and whole vectors only.
TEST(MutualInformation, CameraKernelMatchesTheGenericChainRuleForEveryRowLength) {
  const int border = 3;
  for (int run = 1; run <= 17; ++run) {
    const int cols = run + 2 * border, rows = 14;
    const RowMatrixXd ref = textured(rows, cols, 0.2), img = textured(rows, cols, 0.35);
    const mivs::Intrinsics cam{30.0, 31.0, (cols - 1) / 2.0 + 0.3, (rows - 1) / 2.0 - 0.2};
    const PixelModel m = pixel_model(img, ref, cam, 0.9, border);
    for (const int bins : {4, 8, 16}) {
      const mivs::MIKernel k(ref, std::nullopt, cam, 0.9, bins, border);
      EXPECT_NEAR(k.value(img), mivs::mi_derivatives(m.a, m.b, m.J, &m.K, bins, mivs::HessianKind::kNone).value,
                  1e-12) << "run " << run << ", bins " << bins;
      for (const auto kind : {mivs::HessianKind::kNone, mivs::HessianKind::kFull}) {
        const mivs::MIDerivatives d = k.derivatives(img, kind);
        const mivs::MIDerivatives e = mivs::mi_derivatives(m.a, m.b, m.J, &m.K, bins, kind);
        EXPECT_NEAR(d.value, e.value, 1e-12 * e.value) << "run " << run << ", bins " << bins;
        EXPECT_LT((d.gradient - e.gradient).norm(), 1e-11 * e.gradient.norm()) << "run " << run << ", bins " << bins;
        if (kind == mivs::HessianKind::kFull) {
          EXPECT_LT((d.hessian - e.hessian).norm(), 1e-11 * e.hessian.norm()) << "run " << run << ", bins " << bins;
        }
      }
    }
  }
}

// A mask that cuts the rows into runs of 1 to 12 pixels: the kernel's sums over the masked
// pixel set equal the generic chain rule over the same pixels.
TEST(MutualInformation, CameraKernelMatchesTheGenericChainRuleWithAMask) {
  const int rows = 30, cols = 44, border = 3;
  const RowMatrixXd ref = textured(rows, cols, 0.2), img = textured(rows, cols, 0.35);
  const mivs::Intrinsics cam{40.0, 41.0, 21.7, 14.2};
  mivs::RowMatrixXu8 mask = mivs::RowMatrixXu8::Ones(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = (r * 5) % 13; c < cols; c += 13 + r % 5) mask(r, c) = 0;  // gaps at varying columns
  }
  const PixelModel full = pixel_model(img, ref, cam, 0.9, border);
  std::vector<int> keep;
  int k = 0;
  for (int r = border; r < rows - border; ++r) {
    for (int c = border; c < cols - border; ++c, ++k) {
      if (mask(r, c) != 0) keep.push_back(k);
    }
  }
  const auto n = static_cast<Eigen::Index>(keep.size());
  Eigen::VectorXd a(n), b(n);
  mivs::RowMatrixX6d J(n, 6);
  RowMatrixXd K(n, 36);
  for (Eigen::Index i = 0; i < n; ++i) {
    a[i] = full.a[keep[i]];
    b[i] = full.b[keep[i]];
    J.row(i) = full.J.row(keep[i]);
    K.row(i) = full.K.row(keep[i]);
  }
  for (const int bins : {4, 8, 16}) {
    const mivs::MIKernel kernel(ref, mask, cam, 0.9, bins, border);
    ASSERT_EQ(kernel.pixel_count(), n);
    for (const auto kind : {mivs::HessianKind::kNone, mivs::HessianKind::kFull}) {
      const mivs::MIDerivatives d = kernel.derivatives(img, kind);
      const mivs::MIDerivatives e = mivs::mi_derivatives(a, b, J, &K, bins, kind);
      EXPECT_NEAR(d.value, e.value, 1e-12 * e.value) << "bins " << bins;
      EXPECT_LT((d.gradient - e.gradient).norm(), 1e-11 * e.gradient.norm()) << "bins " << bins;
      if (kind == mivs::HessianKind::kFull) {
        EXPECT_LT((d.hessian - e.hessian).norm(), 1e-11 * e.hessian.norm()) << "bins " << bins;
      }
    }
  }
}

// Intensities within 1e-7 to 1e-3 (in Ibar) of the bin edges, where the histogram pass's
// power moments (HistogramPass::add_group) cancel most when formed into the Parzen
// weights: MI and its derivatives still match the generic chain rule's all-positive sums
// (the full Hessian, which divides by p_ij, only because it keeps the pixel-order pass:
// with the grouped one it was 1.6e-10 off).
TEST(MutualInformation, CameraKernelMatchesTheGenericChainRuleNearBinEdges) {
  const RowMatrixXd ref = textured(60, 80, 0.2), smooth = textured(60, 80, 0.35);
  std::mt19937_64 gen(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const mivs::Intrinsics cam{70.0, 72.0, 39.3, 29.6};
  for (const int bins : {5, 8}) {
    RowMatrixXd img(smooth.rows(), smooth.cols());
    for (int r = 0; r < img.rows(); ++r) {
      for (int c = 0; c < img.cols(); ++c) {
        const double edge = std::round(smooth(r, c) * bins / 255.0);
        const double eps = std::pow(10.0, -3.0 - 4.0 * u(gen)) * (u(gen) < 0.5 ? -1.0 : 1.0);
        img(r, c) = std::clamp((edge + eps) * 255.0 / bins, 0.0, 255.0);
      }
    }
    const PixelModel m = pixel_model(img, ref, cam, 1.1, 3);
    const mivs::MIKernel k(ref, std::nullopt, cam, 1.1, bins, 3);
    for (const auto kind : {mivs::HessianKind::kNone, mivs::HessianKind::kFull}) {
      const mivs::MIDerivatives d = k.derivatives(img, kind);
      const mivs::MIDerivatives e = mivs::mi_derivatives(m.a, m.b, m.J, &m.K, bins, kind);
      EXPECT_NEAR(d.value, e.value, 1e-12 * e.value);
      EXPECT_LT((d.gradient - e.gradient).norm(), 1e-11 * e.gradient.norm());
      if (kind == mivs::HessianKind::kFull) {
        EXPECT_LT((d.hessian - e.hessian).norm(), 1e-11 * e.hessian.norm());
      }
    }
  }
}

// Just below a bin edge, (1 - t)^3 of the Parzen weight is tiny, and the grouped pass forms
// its sum from power moments of order one: the rounding left there once made a marginal
// negative under a positive bin and the MI NaN. Constant images and tiny ramps, within
// 1e-15 to 1e-9 of every edge: finite, and the generic chain rule's all-positive sums.
TEST(MutualInformation, FiniteAndExactJustBelowBinEdges) {
  const RowMatrixXd ref = textured(40, 56, 0.2);
  const mivs::Intrinsics cam{50.0, 52.0, 27.3, 19.6};
  const mivs::MIKernel k(ref, std::nullopt, cam, 0.9, 8, 3);
  for (int edge = 1; edge <= 8; ++edge) {
    for (const double below : {1e-9, 1e-12, 1e-15}) {
      for (const bool ramp : {false, true}) {
        RowMatrixXd img(ref.rows(), ref.cols());
        for (int r = 0; r < img.rows(); ++r) {
          for (int c = 0; c < img.cols(); ++c) {
            img(r, c) = (edge - below * (ramp ? 1 + (r * img.cols() + c) % 7 : 1)) * 255.0 / 8.0;
          }
        }
        const PixelModel m = pixel_model(img, ref, cam, 0.9, 3);
        const mivs::MIDerivatives d = k.derivatives(img, mivs::HessianKind::kNone);
        const mivs::MIDerivatives e = mivs::mi_derivatives(m.a, m.b, m.J, nullptr, 8, mivs::HessianKind::kNone);
        ASSERT_TRUE(std::isfinite(d.value) && d.gradient.allFinite()) << edge << " " << below << " " << ramp;
        EXPECT_NEAR(d.value, e.value, 1e-14) << edge << " " << below << " " << ramp;
        EXPECT_LE((d.gradient - e.gradient).norm(), 1e-11 * e.gradient.norm() + 1e-14) << edge << " " << below;
        EXPECT_EQ(k.value(img), d.value);
      }
    }
  }
}

// Random sizes, bins (4 to 8), masks and images made to be hard for the grouped histogram
// pass: noise, intensities on, just below and just above the bin edges (by 1e-16 to 1), binary
// and smooth images. MI and gradient against the generic chain rule's all-positive sums:
// here at worst 2.5e-16 (value) and 6.6e-14 relative (gradient; binary images, whose
// gradient is zero, 2.6e-16 absolute). In 400 such images of another draw the worst was 6e-11
// relative, from bins of rounding-level mass near the edges (1.5e-13 with the
// pixel-order pass alone).
TEST(MutualInformation, CameraKernelMatchesTheGenericChainRuleOnHardImages) {
  std::mt19937_64 gen(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 120; ++trial) {
    const int rows = 20 + static_cast<int>(u(gen) * 40), cols = 20 + static_cast<int>(u(gen) * 60);
    const int bins = 4 + static_cast<int>(u(gen) * 5);
    const RowMatrixXd ref = textured(rows, cols, 0.1 * trial);
    RowMatrixXd img(rows, cols);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        const double edge = std::round(u(gen) * bins), off = std::pow(10.0, -16.0 * u(gen));
        const double v[6] = {u(gen) * 255.0, edge * 255.0 / bins, (edge - off) * 255.0 / bins,
                             (edge + off) * 255.0 / bins, u(gen) < 0.5 ? 0.0 : 255.0,
                             100.0 + 50.0 * std::sin(0.2 * c) + 1e-9 * u(gen)};
        img(r, c) = std::clamp(v[trial % 6], 0.0, 255.0);
      }
    }
    mivs::RowMatrixXu8 mask = mivs::RowMatrixXu8::Ones(rows, cols);
    if (trial % 3 == 0) {
      for (int r = 0; r < rows; ++r) {
        for (int c = 0; c < cols; ++c) mask(r, c) = (r + 2 * c) % 5 != 0;
      }
    }
    const mivs::Intrinsics cam{0.7 * cols, 0.7 * cols, (cols - 1) / 2.0, (rows - 1) / 2.0};
    const mivs::MIKernel k(ref, mask, cam, 1.0, bins, 3);
    const PixelModel all = pixel_model(img, ref, cam, 1.0, 3);
    std::vector<int> keep;
    for (int r = 3, q = 0; r < rows - 3; ++r) {
      for (int c = 3; c < cols - 3; ++c, ++q) {
        if (mask(r, c) != 0) keep.push_back(q);
      }
    }
    const auto n = static_cast<Eigen::Index>(keep.size());
    Eigen::VectorXd a(n), b(n);
    mivs::RowMatrixX6d J(n, 6);
    for (Eigen::Index i = 0; i < n; ++i) {
      a[i] = all.a[keep[i]], b[i] = all.b[keep[i]], J.row(i) = all.J.row(keep[i]);
    }
    const mivs::MIDerivatives d = k.derivatives(img, mivs::HessianKind::kNone);
    const mivs::MIDerivatives e = mivs::mi_derivatives(a, b, J, nullptr, bins, mivs::HessianKind::kNone);
    ASSERT_TRUE(std::isfinite(d.value) && d.gradient.allFinite()) << "trial " << trial;
    EXPECT_NEAR(d.value, e.value, 1e-14) << "trial " << trial;
    EXPECT_LE((d.gradient - e.gradient).norm(), 1e-10 * e.gradient.norm() + 1e-14) << "trial " << trial;
  }
}

TEST(MutualInformation, HessianAtTheDesiredImageIsNegativeDefinite) {
  const RowMatrixXd ref = textured(60, 80, 0.2);
  const mivs::MIKernel k(ref, std::nullopt, {70.0, 70.0, 39.5, 29.5}, 1.0, 8, 3);
  const mivs::MIDerivatives d = k.derivatives(ref, mivs::HessianKind::kFull);
  const Eigen::SelfAdjointEigenSolver<mivs::Matrix6> eig(d.hessian);
  EXPECT_LT(eig.eigenvalues().maxCoeff(), 0.0);
  EXPECT_TRUE(d.gradient.allFinite());
}

TEST(Validation, BadInputsThrowNamingTheArgument) {
  const RowMatrixXd ref = textured(10, 10, 0.0);
  const mivs::Intrinsics cam{10.0, 10.0, 4.5, 4.5};
  EXPECT_THROW(mivs::MIKernel(ref, std::nullopt, cam, 1.0, 3, 1), std::invalid_argument);
  EXPECT_THROW(mivs::MIKernel(ref, std::nullopt, cam, -1.0, 8, 1), std::invalid_argument);
  EXPECT_THROW(mivs::MIKernel(ref, std::nullopt, {0.0, 1.0, 0.0, 0.0}, 1.0, 8, 1), std::invalid_argument);
  EXPECT_THROW(mivs::MIKernel(ref, mivs::RowMatrixXu8::Zero(10, 10), cam, 1.0, 8, 1), std::invalid_argument);
  const mivs::MIKernel k(ref, std::nullopt, cam, 1.0, 8, 1);
  RowMatrixXd bad = ref;
  bad(3, 3) = std::nan("");
  try {
    k.value(bad);
    FAIL() << "NaN accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("image"), std::string::npos);
  }
  EXPECT_THROW(k.value(RowMatrixXd::Zero(9, 10)), std::invalid_argument);
  EXPECT_THROW(mivs::PhotometricKernel(ref, std::nullopt, cam, 0.0, 1), std::invalid_argument);
}

TEST(Validation, BadPixelsOutsideThePixelSetAreFoundInStridedImagesToo) {
  // check_intensities_outside takes contiguous images as one range per gap, the others row by row
  const RowMatrixXd ref = textured(12, 14, 0.0);
  const mivs::Intrinsics cam{12.0, 12.0, 6.5, 5.5};
  const mivs::MIKernel k(ref, std::nullopt, cam, 1.0, 8, 2);
  RowMatrixXd wide = RowMatrixXd::Constant(12, 20, 100.0);
  wide.leftCols(14) = ref;
  wide(4, 17) = std::nan("");  // outside the image the kernel sees: ignored
  const Eigen::Ref<const RowMatrixXd> strided(wide.leftCols(14));
  ASSERT_EQ(strided.outerStride(), 20);
  EXPECT_NO_THROW(k.value(strided));
  for (const auto& [r, c] : {std::pair<int, int>{0, 0}, {1, 13}, {5, 1}, {6, 12}, {11, 13}, {4, 5}}) {
    for (const bool contiguous : {true, false}) {
      RowMatrixXd bad_wide = wide;
      bad_wide(r, c) = -1.0;
      const RowMatrixXd bad = bad_wide.leftCols(14);
      try {
        if (contiguous) {
          k.value(bad);
        } else {
          k.value(Eigen::Ref<const RowMatrixXd>(bad_wide.leftCols(14)));
        }
        FAIL() << "-1 at (" << r << ", " << c << ") accepted";
      } catch (const std::invalid_argument& e) {
        const std::string where = "at (" + std::to_string(r) + ", " + std::to_string(c) + ")";
        EXPECT_NE(std::string(e.what()).find(where), std::string::npos) << e.what();
      }
    }
  }
}

TEST(Photometric, NormalEquationsAreSymmetricAndZeroErrorGivesZeroRhs) {
  const RowMatrixXd ref = textured(30, 40, 0.5);
  const mivs::PhotometricKernel k(ref, std::nullopt, {35.0, 35.0, 19.5, 14.5}, 1.0, 1);
  const mivs::PhotometricTerms t = k.terms(ref, ref, true);
  EXPECT_EQ(t.cost, 0.0);
  EXPECT_EQ(t.rhs.norm(), 0.0);
  EXPECT_LT((t.normal - t.normal.transpose()).norm(), 1e-9 * t.normal.norm());
}

}  // namespace
