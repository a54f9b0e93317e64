/// \file validate.hpp
/// Checks at the boundary of the kernel: each throws std::invalid_argument
/// (ValueError in Python) naming the argument, the expected and the actual value.
#pragma once

#include <cstdint>
#include <cstring>

#include "mivs/pixel_set.hpp"
#include "mivs/types.hpp"

namespace mivs {

/// Every value finite and in [0, 255] (one pass).
void check_intensities(const ImageRef& image, const char* name);

/// Non-zero when one of values[0 .. count) is not in [0, 255] (NaN and inf
/// included); branch-free, for the kernels' passes to check the pixels as
/// they read them. For doubles, 0 <= v <= 255 holds exactly when the bit
/// pattern, read as an unsigned integer, is at most that of 255 (negative
/// values have the sign bit, NaN and inf the largest exponents), or v is -0.
inline std::uint64_t out_of_range(const Scalar* values, int count) {
  std::uint64_t top, negative_zero;
  const Scalar top_value = kMaxIntensity, minus_zero = -0.0;
  std::memcpy(&top, &top_value, sizeof top);
  std::memcpy(&negative_zero, &minus_zero, sizeof negative_zero);
  std::uint64_t bad = 0;
  for (int c = 0; c < count; ++c) {
    std::uint64_t bits;
    std::memcpy(&bits, values + c, sizeof bits);
    bad |= static_cast<std::uint64_t>(bits > top) & static_cast<std::uint64_t>(bits != negative_zero);
  }
  return bad;
}

/// check_intensities for the pixels of `image` that are not in `pixels` (the
/// border, masked-out pixels): a kernel pass checks the others as it reads
/// them (out_of_range) and calls check_intensities on failure, which names the
/// first bad pixel in row-major order either way.
void check_intensities_outside(const ImageRef& image, const PixelSet& pixels, const char* name);

/// Focal lengths in [kMinFocal, kMaxFocal], principal point within kMaxPrincipal.
void check_intrinsics(const Intrinsics& camera);

/// Depth in [kMinDepth, kMaxDepth].
void check_depth(Scalar depth);

}  // namespace mivs
