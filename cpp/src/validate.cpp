#include "mivs/validate.hpp"

#include <cmath>
#include <cstdint>
#include <cstring>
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
  // A branch-free scan on the bit patterns: for doubles, 0 <= v <= 255 holds
  // exactly when the pattern, read as an unsigned integer, is at most that of
  // 255 (negative values have the sign bit, NaN and inf the largest exponents),
  // or when v is -0. The search for the culprit runs only on failure.
  std::uint64_t top, negative_zero;
  const Scalar top_value = kMaxIntensity, minus_zero = -0.0;
  std::memcpy(&top, &top_value, sizeof top);
  std::memcpy(&negative_zero, &minus_zero, sizeof negative_zero);
  for (Eigen::Index r = 0; r < image.rows(); ++r) {
    const Scalar* row = image.data() + r * image.outerStride();
    std::uint64_t bad = 0;
    for (Eigen::Index c = 0; c < image.cols(); ++c) {
      std::uint64_t bits;
      std::memcpy(&bits, row + c, sizeof bits);
      bad |= static_cast<std::uint64_t>(bits > top) & static_cast<std::uint64_t>(bits != negative_zero);
    }
    if (bad == 0) continue;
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
