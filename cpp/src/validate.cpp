#include "mivs/validate.hpp"

#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>

namespace mivs {

namespace {

std::string format(Scalar v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

void check_intensities(const ImageRef& image, const char* name) {
  // out_of_range on each row; the search for the culprit runs only on failure
  for (Eigen::Index r = 0; r < image.rows(); ++r) {
    const Scalar* row = image.data() + r * image.outerStride();
    if (out_of_range(row, static_cast<int>(image.cols())) == 0) continue;
    for (Eigen::Index c = 0; c < image.cols(); ++c) {
      const Scalar v = row[c];
      const std::string where = " at (" + std::to_string(r) + ", " + std::to_string(c) + ")";
      if (!std::isfinite(v)) throw std::invalid_argument(std::string(name) + ": contains NaN or inf (" + format(v) + where + ")");
      if (!(v >= 0.0 && v <= kMaxIntensity)) {
        throw std::invalid_argument(std::string(name) + ": intensities must lie in [0, 255], got " + format(v) + where);
      }
    }
  }
}

void check_intensities_outside(const ImageRef& image, const PixelSet& pixels, const char* name) {
  std::uint64_t bad = 0;
  if (image.outerStride() == image.cols()) {  // contiguous rows: each gap between runs is one range
    const Scalar* data = image.data();
    Eigen::Index next = 0;  // the first value not yet checked or covered
    for (const PixelRun& run : pixels.runs()) {
      const Eigen::Index start = run.row * image.cols() + run.col;
      bad |= out_of_range(data + next, static_cast<int>(start - next));
      next = start + run.count;
    }
    bad |= out_of_range(data + next, static_cast<int>(image.size() - next));
    if (bad != 0) check_intensities(image, name);
    return;
  }
  Eigen::Index r = 0, c = 0;  // the first pixel not yet checked or covered
  auto gap_to = [&](Eigen::Index row, Eigen::Index col) {  // checks [(r, c), (row, col)) in row-major order
    for (; r < row; ++r, c = 0) {
      bad |= out_of_range(image.data() + r * image.outerStride() + c, static_cast<int>(image.cols() - c));
    }
    bad |= out_of_range(image.data() + r * image.outerStride() + c, static_cast<int>(col - c));
  };
  for (const PixelRun& run : pixels.runs()) {
    gap_to(run.row, run.col);
    c = run.col + run.count;
  }
  if (image.rows() > 0) gap_to(image.rows() - 1, image.cols());
  if (bad != 0) check_intensities(image, name);
}

void check_intrinsics(const Intrinsics& camera) {
  for (const auto& [name, f] : {std::pair<const char*, Scalar>{"px", camera.px}, {"py", camera.py}}) {
    if (!(f >= kMinFocal && f <= kMaxFocal)) {
      throw std::invalid_argument(std::string("camera: ") + name + " must be in [" + format(kMinFocal) + ", " +
                                  format(kMaxFocal) + "] pixels, got " + format(f));
    }
  }
  for (const auto& [name, c] : {std::pair<const char*, Scalar>{"u0", camera.u0}, {"v0", camera.v0}}) {
    if (!(std::abs(c) <= kMaxPrincipal)) {
      throw std::invalid_argument(std::string("camera: ") + name + " must be finite with |" + name + "| <= " +
                                  format(kMaxPrincipal) + ", got " + format(c));
    }
  }
}

void check_depth(Scalar depth) {
  if (!(depth >= kMinDepth && depth <= kMaxDepth)) {
    throw std::invalid_argument("depth: expected a value in [" + format(kMinDepth) + ", " + format(kMaxDepth) +
                                "] m, got " + format(depth));
  }
}

}  // namespace mivs
