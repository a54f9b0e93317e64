/// \file pixel_set.hpp
/// The pixels a kernel sums over: those inside a border and inside a mask.
#pragma once

#include <vector>

#include "mivs/types.hpp"

namespace mivs {

/// Consecutive pixels of one image row: columns col ... col + count - 1 of `row`.
/// Pixel k of a PixelSet is found by walking the runs in order (row-major).
struct PixelRun {
  int row;
  int col;
  int count;
};

/// Pixels at least `border` pixels from the edge and, when a mask is given,
/// with a non-zero mask value, stored as row runs so that the kernels stream
/// through image rows. Throws std::invalid_argument when none is left.
class PixelSet {
 public:
  PixelSet(Eigen::Index rows, Eigen::Index cols, const RowMatrixXu8* mask, int border);

  const std::vector<PixelRun>& runs() const { return runs_; }
  Eigen::Index size() const { return size_; }
  Eigen::Index rows() const { return rows_; }
  Eigen::Index cols() const { return cols_; }

 private:
  Eigen::Index rows_;
  Eigen::Index cols_;
  Eigen::Index size_ = 0;
  std::vector<PixelRun> runs_;
};

/// Calls f(row, col) for every pixel of the set, in pixel order.
template <class F>
void for_each_pixel(const PixelSet& pixels, F&& f) {
  for (const PixelRun& run : pixels.runs()) {
    for (int c = 0; c < run.count; ++c) f(run.row, run.col + c);
  }
}

}  // namespace mivs
