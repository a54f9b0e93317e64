#include "mivs/validate.hpp"

#include <cmath>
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
  for (Eigen::Index r = 0; r < image.rows(); ++r) {
    const Scalar* row = image.data() + r * image.outerStride();
    for (Eigen::Index c = 0; c < image.cols(); ++c) {
      const Scalar v = row[c];
      if (!(v >= 0.0 && v <= kMaxIntensity)) {  // false for NaN too
        throw std::invalid_argument(std::string(name) + ": intensities must be finite and in [0, 255], got " +
                                    format(v) + " at (" + std::to_string(r) + ", " + std::to_string(c) + ")");
      }
    }
  }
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
