/// \file validate.hpp
/// Checks at the boundary of the kernel: each throws std::invalid_argument
/// (ValueError in Python) naming the argument, the expected and the actual value.
#pragma once

#include "mivs/types.hpp"

namespace mivs {

/// Every value finite and in [0, 255] (one pass).
void check_intensities(const ImageRef& image, const char* name);

/// Focal lengths in [kMinFocal, kMaxFocal], principal point within kMaxPrincipal.
void check_intrinsics(const Intrinsics& camera);

/// Depth in [kMinDepth, kMaxDepth].
void check_depth(Scalar depth);

}  // namespace mivs
