// The checks of a render's arguments: each rejected argument throws InvalidArgument with the
// message "field: what it must be" (render.hpp).
#pragma once

#include <string>

#include "perspective/render.hpp"

namespace perspective::internal {

// Throws InvalidArgument(message) unless `condition` holds.
inline void require(bool condition, const std::string& message) {
    if (!condition) throw InvalidArgument(message);
}

// Checks the inputs, the camera and the options of a render, including the bounds that make every
// render end: a step growth of at least 1e-9, a longest step of at least D / 1e8, and at most 1e8
// samples a column.
void validate(const Grid& dem, const Grid& shade, const FrameMap& map, const Camera& camera, const Options& options,
              const Outputs& outputs);

}  // namespace perspective::internal
