// The knot path of one column: where its azimuth a runs on the DEM. At every lattice knot m (map
// distance m L, L the frame map's step) the DEM position is the frame map's,
//   p_m = locate(m L sin a, m L cos a),
// and between knots it is linear in distance,
//   p(d) = p_m + f (p_{m+1} - p_m),  m = floor(d / L), f = d / L - m,
// whose chord error the frame map's step keeps, with the map's own bilinear error, within 1e-4 DEM
// cells (api._frame_map).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "perspective/terrain.hpp"
#include "schedule.hpp"

namespace perspective::internal {

// floor(v) for a finite grid coordinate v, clamped to +-1e9 first (a coordinate may lie anywhere the
// frame map says, far off the DEM): with the clamp the int cast is defined, and it is cheaper than
// std::floor, a library call without SSE4.1.
inline double node_floor(double v) {
    const double clamped = std::clamp(v, -1e9, 1e9);
    const double truncated = static_cast<double>(static_cast<int>(clamped));
    return truncated > clamped ? truncated - 1.0 : truncated;
}

// DEM positions of a column's lattice knots; NaN where a knot lies off the frame map.
struct ColumnPath {
    std::vector<double> col;  // DEM column of knot m
    std::vector<double> row;  // DEM row of knot m

    void resize(int knots) {
        col.resize(knots);
        row.resize(knots);
    }

    // Places the schedule's knots along the azimuth whose sine and cosine are given.
    void place(const FrameMap& map, const DistanceSchedule& schedule, double sin_az, double cos_az) {
        for (int m = 0; m < schedule.knots; ++m) {
            const double d = m * schedule.knot_step;
            double c, r;
            if (map.locate(d * sin_az, d * cos_az, c, r)) {
                col[m] = c;
                row[m] = r;
            } else {
                col[m] = row[m] = NAN;
            }
        }
    }

    // DEM position at a step's distance, linear between its knots.
    void position(const ScheduleStep& step, double& c, double& r) const { position(step.knot, step.fraction, c, r); }

    // The same, `fraction` of the way from knot m to knot m + 1.
    void position(int m, double fraction, double& c, double& r) const {
        c = col[m] + fraction * (col[m + 1] - col[m]);
        r = row[m] + fraction * (row[m + 1] - row[m]);
    }
};

}  // namespace perspective::internal
