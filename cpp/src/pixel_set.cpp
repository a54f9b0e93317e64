#include "mivs/pixel_set.hpp"

#include <stdexcept>

namespace mivs {

PixelSet::PixelSet(Eigen::Index rows, Eigen::Index cols, const RowMatrixXu8* mask, int border)
    : rows_(rows), cols_(cols) {
  if (mask != nullptr && (mask->rows() != rows || mask->cols() != cols)) {
    throw std::invalid_argument("mask: shape must equal the image shape");
  }
  for (Eigen::Index r = border; r < rows - border; ++r) {
    Eigen::Index c = border;
    while (c < cols - border) {
      if (mask != nullptr && (*mask)(r, c) == 0) {
        ++c;
        continue;
      }
      const Eigen::Index start = c;
      while (c < cols - border && (mask == nullptr || (*mask)(r, c) != 0)) ++c;
      runs_.push_back({static_cast<int>(r), static_cast<int>(start), static_cast<int>(c - start)});
      size_ += c - start;
    }
  }
  if (size_ == 0) {
    throw std::invalid_argument("mask: no pixel left to compute on (image too small or mask empty)");
  }
}

}  // namespace mivs
