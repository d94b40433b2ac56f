// Upper bounds of what terrain can show, from the DEM's max levels, for the shortcuts: skipping
// hidden stretches of a column, stopping a column early, and the crest tests.
//
// Terrain no higher than `top` at map distance t in [a, b] is seen at most at
//   tan(e) <= max over t of e(t) = (top - eye) / t - c t,  c = (1 - k) / 2R
// (elevation_bound), which projects to the row H/2 - s e (row_bound). The max levels give `top`
// over a box of the DEM (MaxHeightBound); each lattice segment's box around a column's knots gives a
// bound for the terrain from there to the reach, per column (ColumnBound) or shared by a group of
// neighbouring columns (GroupBound). A stretch between two steps is hidden below a row when the
// exact walk on the bilinear surface (cell_walk.hpp) finds it below, or else the box bound does
// (StretchTest).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "cell_walk.hpp"
#include "column_path.hpp"
#include "projection.hpp"
#include "scene.hpp"

namespace perspective::internal {

// Upper bound of tan(elevation) over map distances t in [a, b] of terrain no
// higher than `rise` above the eye: the maximum of e(t) = rise / t - c t, with
// c = (1 - k) / 2R. For rise >= 0, e decreases, so the bound is e(a); for
// rise < 0, e peaks at t* = sqrt(-rise / c), clamped to [a, b].
inline double elevation_bound(double rise, double c, double a, double b) {
    double t = a;
    if (rise < 0.0) t = std::clamp(c > 0.0 ? std::sqrt(-rise / c) : b, a, b);
    return rise / t - c * t;
}

// The highest image row (smallest row number) that terrain no higher than `top` can project to
// between map distances a and b of the column that `projection` projects.
inline double row_bound(const ColumnProjection& projection, double top, double a, double b) {
    return projection.row(elevation_bound(top - projection.eye, projection.drop_factor, a, b));
}

// The highest heights of the DEM over boxes of level-0 coordinates, from its max levels: those built
// from level 0, which bound a read at any level of detail, or, where the levels are read apart, those
// of each level's own grid, which bound the reads of that level.
class MaxHeightBound {
public:
    explicit MaxHeightBound(const Scene& scene)
        : levels_(scene.max_heights), schedule_(scene.schedule), nodata_height_(static_cast<float>(scene.nodata_top)) {
        for (int k = 0; k < max_levels; ++k) {
            level_max_[k] = scene.level_max[k];
            if (scene.level_max[k] != nullptr) {
                per_level_ = true;
                origin_col_[k] = scene.dem->origin_col(k);
                origin_row_[k] = scene.dem->origin_row(k);
            }
        }
    }

    bool available() const { return levels_ != nullptr || per_level_; }

    // The highest value of the max levels over the level-0 box [col_min, col_max] x [row_min, row_max],
    // widened by the nodes that a bilinear read at levels of detail `level_lo` to `level_hi` can reach
    // from inside it; -inf when the box lies off the DEM or holds only nodata; +inf where nothing is known.
    [[gnu::pure]] double top_in_box(double col_min, double col_max, double row_min, double row_max, int level_lo,
                                    int level_hi) const;

    // The highest value of level `k` of max levels `levels` over its nodes (j0..j1, i0..i1), as far as
    // they lie on the level; -inf when none does. Level 0 is the DEM's grid itself, whose nodata
    // (NaN) nodes count as `nodata_height` (the levels above were built so, see Pyramid); the DEM has
    // none where that is NaN.
    static double top_of_nodes(const Pyramid& levels, int k, int j0, int j1, int i0, int i1, float nodata_height) {
        const Grid& grid = levels.level(k);
        j0 = std::max(j0, 0);
        i0 = std::max(i0, 0);
        j1 = std::min(j1, grid.cols - 1);
        i1 = std::min(i1, grid.rows - 1);
        double top = -std::numeric_limits<double>::infinity();
        for (int i = i0; i <= i1; ++i) {
            for (int j = j0; j <= j1; ++j) {
                const float z = grid.at(i, j);
                top = std::max(top, static_cast<double>(k > 0 || !std::isnan(z) ? z : nodata_height));
            }
        }
        return top;
    }

private:
    // The highest value over the nodes (j0..j1, i0..i1) of the base of `levels`, from the finest of
    // its levels whose nodes cover them three or fewer to a side.
    double top_over(const Pyramid& levels, int j0, int j1, int i0, int i1) const {
        int k = 0;
        while (k + 1 < levels.levels() && std::max(j1 - j0, i1 - i0) >= (2 << k)) ++k;
        return top_of_nodes(levels, k, j0 >> k, j1 >> k, i0 >> k, i1 >> k, nodata_height_);
    }
    // The bound of the bilinear reads of level k inside the box, from that level's own max levels;
    // +inf where the box reaches beyond its grid.
    double level_top(int k, double col_min, double col_max, double row_min, double row_max) const;

    const Pyramid* levels_;
    const DistanceSchedule* schedule_;
    float nodata_height_;  // what a nodata node of the DEM counts as: Scene::nodata_top (NaN: no nodata)
    bool per_level_ = false;
    const Pyramid* level_max_[max_levels] = {};
    int origin_col_[max_levels] = {};
    int origin_row_[max_levels] = {};
};

// The bound of each lattice segment of a column: the max levels over the box of the segment's knots.
class SegmentBound {
public:
    SegmentBound(const Scene& scene, const MaxHeightBound& heights)
        : schedule_(*scene.schedule), heights_(heights), eye_(scene.eye), reach_(scene.options->reach) {}

    // The highest value of the max levels over the box of lattice segment m around both its knots on
    // each of `sides` paths, widened by `widen` level-0 cells and (top_in_box) by what a read at the
    // segment's level of detail can reach; -inf off the DEM; NaN where one of those knots is off the frame map.
    double top(int m, const ColumnPath* paths, int sides, double widen) const;

    // Where lattice segment m ends: a knot step on from its start, or the reach.
    double end(int m) const { return std::min((m + 1) * schedule_.knot_step, reach_); }

    // The highest tangent of elevation that terrain no higher than `top` can show at in lattice segment m.
    double tangent(int m, double top) const {
        const double a = m * schedule_.knot_step;
        return elevation_bound(top - eye_, schedule_.drop_factor, std::max(a, schedule_.min_step), end(m));
    }

private:
    const DistanceSchedule& schedule_;
    const MaxHeightBound& heights_;
    double eye_;
    double reach_;
};

// The early-exit bound that neighbouring columns of a tile share: groups whose azimuths span a cell
// or less at the reach.
class GroupBound {
public:
    GroupBound(const Camera& camera, const Options& options, const DistanceSchedule& schedule, int max_columns);

    // Columns that share a bound.
    int columns() const { return columns_; }

    // Sets the tangents of the highest elevation that terrain from the start of each lattice segment to
    // the reach can show at, for the group of columns first..last: the box of each segment around both
    // outer columns' knots, widened by a cell for the paths between them (bowed from the chord by
    // millimetres) and by what a read at the segment's level of detail can reach. False, leaving them
    // unset, where an outer column's knot lies off the frame map.
    bool bound(int first, int last, const FrameMap& map, const SegmentBound& segments);

    bool bounded = false;         // `tangent` holds the current column's group's bound
    std::vector<double> tangent;  // per segment: tangent of the highest elevation the group can show from there on

private:
    const Camera& camera_;
    const DistanceSchedule& schedule_;
    int columns_ = 1;
    ColumnPath outer_[2];  // knots of the group's outer columns
};

// A column's early-exit bound: rows[m] is the highest image row (the smallest row number) that any
// terrain between the start of segment m and the reach could show at; +inf when there is none.
struct ColumnBound {
    std::vector<double> rows;

    // From the column's group when it is bounded, else from the box of each segment around the column's knots.
    void set(const GroupBound& group, const SegmentBound& segments, const ColumnPath& path,
             const ColumnProjection& projection);
};

// What the hidden-stretch test found of a stretch.
struct Stretch {
    bool hidden = false;        // no terrain over it can project above the row tested
    double hidden_up_to = 0.0;  // when not hidden: the distance up to which the exact walk found it below
};

// The hidden-stretch test of a column.
class StretchTest {
public:
    StretchTest(const Scene& scene, const ColumnPath& path, const CellWalk& walk, const MaxHeightBound& heights,
                const ColumnProjection& projection)
        : path_(path), walk_(walk), heights_(heights), projection_(projection), eye_(scene.eye) {}

    // True when no terrain the column reads between steps `start` and `end` can project above image
    // row `lowest_useful_row`: the exact walk where it decides, else the max levels over the box that
    // holds the column's path there (its ends and the knots between), widened by the nodes a bilinear
    // read at the level of detail there can reach, with elevation_bound for the elevation.
    // When not hidden, hidden_up_to is the distance up to which the exact walk found the surface
    // below that row (start.distance if none). Pure, so that the march keeps its state in registers
    // across the call.
    [[gnu::pure]] Stretch test(const ScheduleStep& start, const ScheduleStep& end, double lowest_useful_row) const;

private:
    // Where the surface that the samples read (the bilinear one of level start.level) lies against image
    // row `lowest_useful_row` along the path from `start` (DEM position c0, r0) to `end` (c1, r1): the
    // test is quadratic in the distance in each cell, checked at the ends and the vertex. Unknown where
    // the path crosses max_surface_pieces cells or more, leaves the frame map or the level's interior,
    // or meets nodata. `hidden_up_to` is moved on to the end of each stretch walked that is below.
    Surface surface_below(const ScheduleStep& start, const ScheduleStep& end, double c0, double r0, double c1,
                          double r1, double lowest_useful_row, double* hidden_up_to) const;

    const ColumnPath& path_;
    const CellWalk& walk_;
    const MaxHeightBound& heights_;
    const ColumnProjection& projection_;
    double eye_;
};

}  // namespace perspective::internal
