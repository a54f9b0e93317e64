// The joint histogram of a source's pixels: HistogramPass over its runs.
// Internal to the kernel: included by cpp/src/mi/chain.hpp only.
#pragma once

#include "histogram_pass.hpp"

namespace mivs {
namespace {

/// Whether joint_histogram takes the pixels in the grouped order (given a buffer for it).
bool histogram_by_groups(const ReferenceBins& bins, int n_bins) {
#if defined(__AVX512F__) && defined(__AVX512DQ__)
  return n_bins <= HistogramPass::kMaxGroupBins && !bins.rank.empty();
#else
  (void)bins, (void)n_bins;
  return false;
#endif
}

/// The joint histogram of a source's pixels against the reference's bins; with
/// `grouped`, also every pixel's Ibar in the grouped order, which the pass then
/// works in where histogram_by_groups() says so (HistogramPass::add_group), else
/// HistogramPass::add leaves it.
/// The pass checks the values it reads: when one is out of range,
/// src.reject_values() throws the error that names it.
template <class Source>
JointHistogram joint_histogram(const Source& src, const ReferenceBins& bins, int n_bins,
                               Scalar* grouped = nullptr) {
  HistogramPass pass(n_bins);
#if defined(__AVX512F__) && defined(__AVX512DQ__)
  if (grouped != nullptr && histogram_by_groups(bins, n_bins)) {
    Eigen::Index k0 = 0;
    for (const PixelRun& run : src.runs()) {
      pass.scatter(src.values(run), run.count, &bins.rank[k0], grouped);
      k0 += run.count;
    }
    if (pass.out_of_range()) src.reject_values();
    for (int fb = 0; fb < n_bins; ++fb) {
      const int p = bins.group[fb];
      pass.add_group(grouped + p, &bins.t_sorted[p], bins.group[fb + 1] - p, fb);
    }
    return pass.finish(src.size());
  }
#endif
  Eigen::Index k0 = 0;
  for (const PixelRun& run : src.runs()) {
    pass.add(src.values(run), run.count, bins, k0, grouped);
    k0 += run.count;
  }
  if (pass.out_of_range()) src.reject_values();
  return pass.finish(src.size());
}

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
/// joint_histogram (up to kMaxPairBins bins), which also leaves every pixel's moments offset
/// and t in pair and t (HistogramPass::keep).
template <class Source>
JointHistogram joint_histogram_keeping(const Source& src, const ReferenceBins& bins, int n_bins, int* pair,
                                       Scalar* t) {
  HistogramPass pass(n_bins);
  pass.keep(pair, t);
  Eigen::Index k0 = 0;
  for (const PixelRun& run : src.runs()) {
    pass.add(src.values(run), run.count, bins, k0);
    k0 += run.count;
  }
  if (pass.out_of_range()) src.reject_values();
  return pass.finish(src.size());
}
#endif

}  // namespace
}  // namespace mivs
