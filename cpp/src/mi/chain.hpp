// The chain rule of every image model: which passes run, in what order.
// Internal to the kernel: included by cpp/src/mutual_information.cpp only.
#pragma once

#include "../jacobian_sum.hpp"
#include "joint_histogram.hpp"
#include "row_hessian.hpp"
#include "scores.hpp"

namespace mivs {
namespace {

/// The chain rule shared by every image model. `Source` provides size(),
/// runs() (PixelRun, row-major pixel order), values(run) (the run's raw
/// intensities, contiguous), jacobian(run, c, k, out) (dI_k/dv of pixel k,
/// the c-th of its run, raw units, into a plain array: Eigen temporaries in
/// this loop cost store-forwarding stalls), add_second_order(run, c, k, w, J, c2, h)
/// (h += w J^T J + c2 d2I_k/dv2, upper triangle, J = dIbar_k/dv), and, when
/// kRowGradient is true, jacobian_sum() and add_scores(run, k0, scores, index, sum):
/// sum += the run's scores times dI/dv (JacobianSum), for the gradient of a camera.
template <class Source>
MIDerivatives mi_chain(const Source& src, const ReferenceBins& bins, int n_bins, HessianKind kind,
                       bool with_gradient) {
  const Scalar scale = n_bins / kMaxIntensity;  // eq. (12)
  const Eigen::Index n = src.size();
  MIDerivatives out;

  const bool with_hessian = kind != HessianKind::kNone;
  // The gradient alone of a camera (the work of eq. (21)): the histogram pass
  // also leaves every Ibar in the grouped order, GroupedScores replaces each with
  // its score, and add_scores sums them row by row, each pixel's gathered from
  // its place (rank). In place and gathered, not stored back in pixel order: a
  // second buffer of N values made the call's data outgrow the 2 MB L2 of the
  // machine measured (docs/performance.md).
  const bool pair_scores = Source::kRowGradient && with_gradient && !with_hessian && n_bins <= kMaxPairBins;
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  // AVX2 builds look every pixel's coefficients up by its pair (no permute across a register
  // to look them up by fa in a group), so they score the pixels row by row instead, from the
  // pair offsets and t the histogram pass leaves (two buffers of N values: the machine
  // measured, an AMD EPYC with 512 KB of L2, holds neither layout's data in L2).
  const bool by_pixels = pair_scores;
#else
  const bool by_pixels = false;
#endif
  const bool grouped = pair_scores && !by_pixels && !bins.rank.empty();
  // The Hessians keep the all-positive sums of the pixel-order pass: their first-order terms
  // divide by p_ij, which the grouped pass's power moments know only to ~1e-18 absolute (for
  // intensities within 1e-7 to 1e-3 of the bin edges, 1.6e-10 relative error in the full
  // Hessian with one-bin passes, against 3e-15; with the two-bin windows the value stays
  // within 3e-15 there and the gradient within 3.2e-13, tests/cpp:
  // CameraKernelMatchesTheGenericChainRuleNearBinEdges, to 1e-12 and 1e-11).
  const bool by_groups = !with_hessian && histogram_by_groups(bins, n_bins);
  Scalar* ibar = grouped || by_groups ? scratch(static_cast<std::size_t>(n)) : nullptr;  // then the scores
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  int* pair_offsets = by_pixels ? int_scratch(static_cast<std::size_t>(n)) : nullptr;
  Scalar* t_kept = by_pixels ? scratch(static_cast<std::size_t>(n)) : nullptr;
  const JointHistogram h = by_pixels ? joint_histogram_keeping(src, bins, n_bins, pair_offsets, t_kept)
                                     : joint_histogram(src, bins, n_bins, ibar);
#else
  const JointHistogram h = joint_histogram(src, bins, n_bins, ibar);
#endif
  out.value = mutual_information(h);
  if (!with_gradient) return out;

  const std::vector<Scalar> g = log_ratio_table(h);
  const bool full = kind == HessianKind::kFull;
  Scalar grad[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  if constexpr (Source::kRowGradient) {
    if (grouped) {
      GroupedScores(g, h).run(ibar, bins, ibar);
      JacobianSum sum = src.jacobian_sum();
      Eigen::Index k0 = 0;
      for (const PixelRun& run : src.runs()) {
        src.add_scores(run, k0, ibar, &bins.rank[k0], sum);
        k0 += run.count;
      }
      sum.finish(grad);
    }
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
    if (by_pixels) {
      const GroupedScores table(g, h);
      JacobianSum sum = src.jacobian_sum();
      std::vector<Scalar> scores;
      const std::size_t copy_stride = HistogramPass::copy_stride(n_bins);
      Eigen::Index k0 = 0;
      for (const PixelRun& run : src.runs()) {
        scores.resize(static_cast<std::size_t>(run.count));
        table.run_pixels(pair_offsets + k0, t_kept + k0, run.count, &bins.t[k0], copy_stride, scores.data());
        src.add_scores(run, k0, scores.data(), nullptr, sum);
        k0 += run.count;
      }
      sum.finish(grad);
    }
#endif
  }
  std::vector<RowVector6> dp(with_hessian ? h.joint.size() : 0, RowVector6::Zero());
  Matrix6 second = Matrix6::Zero();  // sum_k (w_k J^T J + s_k K_k), upper triangle

  bool by_rows = false;  // the Hessians of a camera at constant depth, CameraRowHessian
  if constexpr (Source::kRowGradient) {
    if (with_hessian && n_bins <= kMaxPairBins && src.inv_depth == nullptr) {
      by_rows = true;
      CameraRowHessian rows(g, h, full);
      JacobianSum sum = src.jacobian_sum();
      std::vector<Scalar> scores;
      Eigen::Index k0 = 0;
      for (const PixelRun& run : src.runs()) {
        scores.resize(static_cast<std::size_t>(run.count));
        rows.add_run(src, run, &bins.first[k0], &bins.t[k0], scores.data(), second);
        src.add_scores(run, k0, scores.data(), nullptr, sum);
        k0 += run.count;
      }
      sum.finish(grad);
      dp = rows.dp(h);
    }
  }

  if (!by_rows && !grouped && !by_pixels) {
    Eigen::Index k0 = 0;
    for (const PixelRun& run : src.runs()) {
      const Scalar* values = src.values(run);
      for (int c = 0; c < run.count; ++c) {
        const Eigen::Index k = k0 + c;
        const BinPosition a = bin_position(values[c] * scale, n_bins);
        const Weights4 dwa = parzen_weights_d1(a.t);
        const Weights4 wb = parzen_weights(bins.t[k]);
        const int fb = bins.first[k];
        const Scalar s = pixel_score(g.data(), h.stride, h.bin_index(a.first, fb), dwa, wb);
        Scalar J[6];
        src.jacobian(run, c, k, J);  // dI_k/dv; dIbar_k/dv = scale J
        for (int d = 0; d < 6; ++d) grad[d] += s * J[d];  // eq. (16) with eqs. (18), (19)
        if (!with_hessian) continue;
        for (int d = 0; d < 6; ++d) J[d] *= scale;
        for (int m = 0; m < 4; ++m) {
          RowVector6* cell = &dp[h.bin_index(a.first + m, fb)];
          for (int q = 0; q < 4; ++q) {
            const Scalar cw = dwa[m] * wb[q];
            for (int d = 0; d < 6; ++d) cell[q][d] += cw * J[d];
          }
        }
        if (full) {
          const Weights4 d2wa = parzen_weights_d2(a.t);
          const Scalar w = pixel_score(g.data(), h.stride, h.bin_index(a.first, fb), d2wa, wb);
          src.add_second_order(run, c, k, w, J, s * scale, second);
        }
      }
      k0 += run.count;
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

}  // namespace
}  // namespace mivs
