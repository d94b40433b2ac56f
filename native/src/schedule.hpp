// The distance schedule: the map distances sampled along every image column, the same for all
// columns, and what any column needs at each of them.
//
// The paper's growing step (method paper, section 3): from distance d the next is
//   d' = min(d + clamp(g d, min_step, longest(k)), D),  g = max(growth_pixels p / f, min_growth),
// with p / f the angle of one pixel, D the reach and longest(k) = max_step_cells * cell_size * 2^k
// the longest step at the level of detail k read at d (Uniform: every step longest(k)). Level k
// (cells 2^k times the DEM's) serves from
//   d_k = cell_size 2^k / (lod_pixels p / f),
// where its cell is no wider than lod_pixels footprints of a pixel. Each distance carries 1 / d,
// the curvature drop c d^2 (c = earth_drop_factor, camera.hpp), its lattice knot m = floor(d / L)
// with the fraction d / L - m (L the frame map's step) and its level.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "perspective/render.hpp"

namespace perspective::internal {

constexpr int max_levels = 12;                    // levels of detail at most (2^11 cells a node)
constexpr std::size_t max_table_steps = 1 << 20;  // longer schedules are generated per column, not kept

// One distance of the schedule and what any column needs of it there.
struct ScheduleStep {
    double distance = 0.0;  // map distance from the observer, metres
    double inverse = 0.0;   // 1 / distance
    double drop = 0.0;      // curvature drop at the distance, (1 - k) d^2 / 2R, metres
    double fraction = 0.0;  // where the distance lies between lattice knots `knot` and `knot + 1`, 0 to 1
    int knot = 0;           // the lattice knot at or before the distance
    int level = 0;          // level of detail read there
};

// Distance from which level of detail k serves: d_k = cell_size 2^k / (lod_pixels * pixel_angle).
inline double level_start(const Options& options, double pixel_angle, int k) {
    return k == 0 ? 0.0 : options.cell_size * std::ldexp(1.0, k) / (options.lod_pixels * pixel_angle);
}

// The levels of detail a render can read: those serving within the reach.
int levels_within_reach(const Options& options, const Camera& camera);

// The distances sampled along every column, the levels of detail and longest steps that go with
// them, and where each level's grid lies in level-0 coordinates.
class DistanceSchedule {
public:
    DistanceSchedule(const Options& options, const Camera& camera, const FrameMap& map, int levels);

    // The first distance of every column.
    double first() const { return std::min(min_step, options_.reach); }

    // The distance after `d`: the paper's growing step, growth * d, between
    // min_step and the longest step of the level read at d; the reach is the last.
    double after(double d) const {
        const double longest = level_max_step_[level_at(d)];
        double step = longest;
        if (options_.schedule == Schedule::Exponential) step = std::clamp(growth_ * d, min_step, longest);
        return std::min(d + step, options_.reach);
    }

    // The level of detail read at distance d: the last k with d_k <= d.
    int level_at(double d) const {
        int k = 0;
        while (k + 1 < level_count && d >= level_from_[k + 1]) ++k;
        return k;
    }

    // The step at distance d.
    ScheduleStep step(double d) const {
        ScheduleStep s;
        s.distance = d;
        s.inverse = 1.0 / d;
        s.drop = drop_factor * d * d;
        const double g = d * inverse_knot_step;
        s.knot = g < knots - 2 ? static_cast<int>(g) : knots - 2;  // compared before the cast: g may be huge
        s.fraction = g - s.knot;
        s.level = level_at(d);
        return s;
    }

    double drop_factor = 0.0;        // c = (1 - k) / 2R (earth_drop_factor), or 0 without curvature
    double min_step = 0.0;           // shortest step, metres
    int level_count = 1;             // levels of detail
    double level_scale[max_levels] = {};   // level k's cells per level-0 cell, 2^-k
    double level_offset[max_levels] = {};  // level-0 coordinate of level k's first node, (2^k - 1) / 2
    double origin_col[max_levels] = {};    // node of the full level k where level k's grid starts (Pyramid::origin_col)
    double origin_row[max_levels] = {};
    double knot_step = 1.0;          // lattice spacing along a column, metres
    double inverse_knot_step = 1.0;
    int segments = 1;                // lattice segments out to the reach
    int knots = 3;                   // lattice knots a column places (one spare beyond the reach)
    std::vector<ScheduleStep> table; // every step in order, or empty when there are over max_table_steps

private:
    const Options& options_;
    double growth_ = 0.0;
    double level_max_step_[max_levels] = {};
    double level_from_[max_levels] = {};
};

}  // namespace perspective::internal
