/// \file pixel_set.hpp
/// The pixels a kernel sums over: those inside a border and inside a mask.
#pragma once

#include <vector>

#include "mivs/types.hpp"

namespace mivs {

/// Row and column of one pixel.
struct Pixel {
  int r;
  int c;
};

/// Pixels at least `border` pixels from the edge and, when a mask is given,
/// with a non-zero mask value. Throws std::invalid_argument when none is left.
class PixelSet {
 public:
  PixelSet(Eigen::Index rows, Eigen::Index cols, const RowMatrixXu8* mask, int border);

  const std::vector<Pixel>& pixels() const { return pixels_; }
  Eigen::Index size() const { return static_cast<Eigen::Index>(pixels_.size()); }
  Eigen::Index rows() const { return rows_; }
  Eigen::Index cols() const { return cols_; }

 private:
  Eigen::Index rows_;
  Eigen::Index cols_;
  std::vector<Pixel> pixels_;
};

}  // namespace mivs
