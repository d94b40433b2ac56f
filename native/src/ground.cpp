// The ground seen at each pixel of a render (ground.hpp): the pixel's map
// distance along its column's azimuth, through the frame map onto the DEM.
#include "perspective/ground.hpp"

#include <algorithm>
#include <cmath>
#include <thread>
#include <vector>

namespace perspective {

namespace {

// Rows [first, last) of ground_points.
void ground_rows(int first, int last, const float* distance, int cols, const double* sin_az, const double* cos_az,
                 const FrameMap& map, const Grid& dem, const NodeTransform& t, double* x, double* y, double* z) {
    for (int r = first; r < last; ++r) {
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

}  // namespace

void ground_points(const float* distance, int rows, int cols, const double* sin_az, const double* cos_az,
                   const FrameMap& map, const Grid& dem, const NodeTransform& t, double* x, double* y, double* z) {
    // Bands of rows on every core: each pixel is independent of the others.
    const int threads = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, std::max(1, rows / 64));
    std::vector<std::thread> pool;
    for (int k = 1; k < threads; ++k) {
        pool.emplace_back(ground_rows, rows * k / threads, rows * (k + 1) / threads, distance, cols, sin_az, cos_az,
                          std::cref(map), std::cref(dem), std::cref(t), x, y, z);
    }
    ground_rows(0, rows / threads, distance, cols, sin_az, cos_az, map, dem, t, x, y, z);
    for (auto& thread : pool) thread.join();
}

}  // namespace perspective
