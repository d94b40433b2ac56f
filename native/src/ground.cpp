// The ground seen at each pixel of a render (ground.hpp): the pixel's map
// distance along its column's azimuth, through the frame map onto the DEM.
#include "perspective/ground.hpp"

#include <cmath>

namespace perspective {

void ground_points(const float* distance, int rows, int cols, const double* sin_az, const double* cos_az,
                   const FrameMap& map, const Grid& dem, const NodeTransform& t, double* x, double* y, double* z) {
    for (int r = 0; r < rows; ++r) {
        for (int k = 0; k < cols; ++k) {
            const std::size_t i = static_cast<std::size_t>(r) * cols + k;
            const double d = distance[i];
            double col = 0.0, row = 0.0;
            if (!std::isfinite(d) || !map.locate(d * sin_az[k], d * cos_az[k], col, row)) {
                x[i] = y[i] = z[i] = NAN;
                continue;
            }
            x[i] = t[0] + col * t[1] + row * t[2];
            y[i] = t[3] + col * t[4] + row * t[5];
            z[i] = bilinear(dem, col, row);
        }
    }
}

}  // namespace perspective
