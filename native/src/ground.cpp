// The ground seen at each pixel of a render (ground.hpp): the pixel's map
// distance along its column's azimuth, through the frame map onto the DEM.
#include "perspective/ground.hpp"

#include <cmath>

#include "row_bands.hpp"

namespace perspective {

namespace {

// Rows [first, last) of ground_points. The frame map, the levels and the transform are copied into
// locals: the stores to x, y and z may alias what they point at, so fields read through the
// references would be loaded again after every store.
void ground_rows(int first, int last, const float* distance, int cols, const double* sin_az, const double* cos_az,
                 const FrameMap& frame_map, const GroundLevels& ground_levels, const NodeTransform& transform,
                 double* x, double* y, double* z) {
    const FrameMap map = frame_map;
    const GroundLevels levels = ground_levels;
    const int count = static_cast<int>(levels.grids.size());
    const double t0 = transform[0], t1 = transform[1], t2 = transform[2];
    const double t3 = transform[3], t4 = transform[4], t5 = transform[5];
    for (int r = first; r < last; ++r) {
        const std::size_t row_start = static_cast<std::size_t>(r) * cols;
        const float* d_row = distance + row_start;
        double *x_row = x + row_start, *y_row = y + row_start, *z_row = z + row_start;
        for (int k = 0; k < cols; ++k) {
            const double d = d_row[k];
            double col = 0.0, row = 0.0;
            if (!std::isfinite(d) || !map.locate(d * sin_az[k], d * cos_az[k], col, row)) {
                x_row[k] = y_row[k] = z_row[k] = NAN;
                continue;
            }
            x_row[k] = t0 + col * t1 + row * t2;
            y_row[k] = t3 + col * t4 + row * t5;
            int level = 0;  // schedule.hpp's DistanceSchedule::level_at
            while (level + 1 < count && d >= levels.starts[level + 1]) ++level;
            const double size = std::ldexp(1.0, level), offset = 0.5 * (size - 1.0);
            z_row[k] = bilinear(levels.grids[level], (col - offset) / size - levels.origins[level][0],
                                (row - offset) / size - levels.origins[level][1]);
        }
    }
}

}  // namespace

void ground_points(const float* distance, int rows, int cols, const double* sin_az, const double* cos_az,
                   const FrameMap& map, const GroundLevels& levels, const NodeTransform& t, double* x, double* y,
                   double* z) {
    // Each pixel is independent of the others; sky rows cost next to nothing, so the rows go out in bands.
    internal::in_row_bands(rows, 16, [&] {
        return [&](int first, int last) {
            ground_rows(first, last, distance, cols, sin_az, cos_az, map, levels, t, x, y, z);
        };
    });
}

void ground_points(const float* distance, int rows, int cols, const double* sin_az, const double* cos_az,
                   const FrameMap& map, const Grid& dem, const NodeTransform& t, double* x, double* y, double* z) {
    ground_points(distance, rows, cols, sin_az, cos_az, map, GroundLevels{{dem}, {{0.0, 0.0}}, {0.0}}, t, x, y, z);
}

}  // namespace perspective
