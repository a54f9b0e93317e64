/// \file histogram.hpp
/// Parzen-window joint and marginal histograms and their entropies
/// [DM11, eqs. (6)-(8), (10), (13)].
///
/// Symbols: i indexes the current image's bins, j the reference's; p_ij is the
/// joint probability, p_i and p_j the marginals. Index arithmetic lives in
/// JointHistogram::bin_index alone.
#pragma once

#include <vector>

#include "mivs/bspline.hpp"
#include "mivs/types.hpp"

namespace mivs {

/// Smallest number of histogram bins: the cubic kernel spans 4 bins.
inline constexpr int kMinBins = 4;
/// Largest number of histogram bins (the hard-binned MI_256 uses 256).
inline constexpr int kMaxBins = 256;

/// Joint histogram of (current, reference) intensities with its marginals.
struct JointHistogram {
  explicit JointHistogram(int n_bins)
      : n_bins(n_bins),
        stride(n_bins + 3),
        joint(static_cast<std::size_t>(stride) * stride, 0.0),
        current(stride, 0.0),
        reference(stride, 0.0) {}

  int n_bins;  ///< Nc of [DM11, eq. (12)]
  int stride;  ///< bins per axis, Nc + 3 (bin values -1 ... Nc + 1)
  std::vector<Scalar> joint;      ///< p_ij at bin_index(i, j)
  std::vector<Scalar> current;    ///< p_i
  std::vector<Scalar> reference;  ///< p_j

  /// Flat index of the joint bin at array indices (i, j).
  int bin_index(int i, int j) const { return i * stride + j; }

  /// Adds phi(i - a) phi(j - b) for the 16 bins one pixel touches (unnormalised):
  /// wa, wb are the weights of the bins from array index fa, fb on.
  void accumulate(int fa, const Weights4& wa, int fb, const Weights4& wb) {
    const Scalar b0 = wb[0], b1 = wb[1], b2 = wb[2], b3 = wb[3];  // the stores cannot alias these
    Scalar* row = &joint[bin_index(fa, fb)];
    for (int m = 0; m < 4; ++m, row += stride) {
      const Scalar a = wa[m];
      row[0] += a * b0;
      row[1] += a * b1;
      row[2] += a * b2;
      row[3] += a * b3;
    }
  }

  /// The 4x4 block of joint bins from array index (fa, fb) on.
  using Block = Eigen::Map<Eigen::Matrix<Scalar, 4, 4, Eigen::RowMajor>, Eigen::Unaligned,
                           Eigen::OuterStride<>>;
  using ConstBlock = Eigen::Map<const Eigen::Matrix<Scalar, 4, 4, Eigen::RowMajor>,
                                Eigen::Unaligned, Eigen::OuterStride<>>;
  Block block(int fa, int fb) { return Block(&joint[bin_index(fa, fb)], Eigen::OuterStride<>(stride)); }

  /// Divides by the pixel count and forms the marginals p_i = sum_j p_ij,
  /// p_j = sum_i p_ij [DM11, eq. (13)].
  void normalise(Scalar count);
};

/// Entropies of a normalised joint histogram, natural log [DM11, eqs. (6), (7)].
struct Entropies {
  Scalar current;    ///< H(I)
  Scalar reference;  ///< H(I*)
  Scalar joint;      ///< H(I, I*)
};

/// H(I), H(I*) and H(I, I*) of a normalised histogram; 0 log 0 = 0.
Entropies entropies(const JointHistogram& h);

/// MI = sum_ij p_ij log(p_ij / (p_i p_j)) [DM11, eq. (10)]; 0 log 0 = 0.
Scalar mutual_information(const JointHistogram& h);

/// The table G_ij = log(p_ij / p_i) that weighs every derivative of MI
/// (dMI = sum_ij dp_ij G_ij, since sum_ij dp_ij = 0 and dp_j = 0).
/// Empty bins get 0: no pixel touches them, so their dp_ij is 0 too.
std::vector<Scalar> log_ratio_table(const JointHistogram& h);

}  // namespace mivs
