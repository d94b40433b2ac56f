// The sampler: the terrain of a column at steps of the schedule. At step d the column's DEM position
// p(d) (column_path.hpp), in level k's coordinates
//   c_k = (c - (2^k - 1) / 2) 2^-k - origin_k,
// reads the bilinear height z of level k (terrain.hpp) and projects it to
//   row = H/2 - s (z - eye - c d^2) / d
// (projection.hpp). The march's inner loop: the knots placed for the column and the steps' own
// constants leave it a few multiplications a sample.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include "bounds.hpp"
#include "column_path.hpp"
#include "projection.hpp"
#include "scene.hpp"
#include "shade_source.hpp"

namespace perspective::internal {

// One terrain sample along a column.
struct TerrainSample {
    double distance = 0.0;   // map distance from the observer, metres
    double row = std::numeric_limits<double>::infinity();  // continuous image row it projects to; +inf without terrain
    double level_col = 0.0;  // where it lies on the grid of its level of detail
    double level_row = 0.0;
    int level = 0;           // level of detail it was read from
    double exit_row = -std::numeric_limits<double>::infinity();  // the march stops once the skyline is at or
                                                                  // above this row (ColumnRenderer::nothing_beyond)
    double shade = -1.0;     // brightness, read on first use; -1 until then
    bool valid = false;      // terrain was found there
};

// The brightness of a bilinear read of the hillshade: nodata reads as black.
inline double shade_value(double v) { return std::isnan(v) ? 0.0 : std::clamp(v, 0.0, 255.0); }

// The sample's brightness from the hillshade's levels, read once.
inline double shade_of(const ShadeSource& shade, TerrainSample& s) {
    if (s.shade < 0.0) s.shade = shade_value(shade.read(s.level, s.level_col, s.level_row));
    return s.shade;
}

class Sampler {
public:
    Sampler(const Scene& scene, const ColumnPath& path, const ColumnProjection& projection, const ColumnBound& bound,
            const LevelExtent& extent)
        : scene_(scene), schedule_(*scene.schedule), dem_(*scene.dem), path_(path), projection_(projection),
          bound_(bound), extent_(extent), shade_(scene) {}

    // Samples the terrain at `count` steps of the schedule into `out`. With Shades, a sample that can
    // still fill a row (at or above `fills_below`, half a row over the horizon when it is read: the
    // horizon only rises) reads its shade at once, from the cell of the same level that it read its
    // height in; the other samples read theirs when a fill needs it.
    template <bool Shades = true>
    void evaluate_block(const ScheduleStep* steps, int count, TerrainSample* out, double fills_below) {
        constexpr double infinity = std::numeric_limits<double>::infinity();
        samples_ += count;
        // The loop's constants in locals: the stores into `out` could otherwise alias the members.
        const double eye = scene_.eye, half_height = projection_.half_height, scale = projection_.scale;
        const Pyramid* const shade_levels = Shades ? scene_.shade : nullptr;  // given, or computed where read:
        const bool shade_computed = Shades && scene_.shade_models != nullptr;
        const double* const bounds = bound_.rows.data();
        const double* const knot_col = path_.col.data();
        const double* const knot_row = path_.row.data();
        const double* const inner_col = extent_.inner_col;
        const double* const inner_row = extent_.inner_row;
        const double last_col = extent_.last_col, last_row = extent_.last_row;
        const int last_segment = schedule_.segments - 1;
        for (int i = 0; i < count; ++i) {
            const ScheduleStep& step = steps[i];
            TerrainSample& s = out[i];
            const auto row_of = [&](double z) { return half_height - scale * (z - eye - step.drop) * step.inverse; };
            s.distance = step.distance;
            s.shade = -1.0;
            s.exit_row = bounds[std::min(step.knot, last_segment)];
            // ColumnPath::position, from the knots in locals.
            const int m = step.knot;
            const double c = knot_col[m] + step.fraction * (knot_col[m + 1] - knot_col[m]);
            const double r = knot_row[m] + step.fraction * (knot_row[m + 1] - knot_row[m]);
            const int k = step.level;
            s.level = k;
            const double level_col = (c - schedule_.level_offset[k]) * schedule_.level_scale[k] - schedule_.origin_col[k];
            const double level_row = (r - schedule_.level_offset[k]) * schedule_.level_scale[k] - schedule_.origin_row[k];
            s.level_col = level_col;
            s.level_row = level_row;
            const Grid& grid = dem_.level(k);
            double z;
            if (level_col >= 0.0 && level_row >= 0.0 && level_col < inner_col[k] && level_row < inner_row[k]) {
                // bilinear()'s interior test, with the level's bounds kept in doubles.
                const int j = static_cast<int>(level_col), i = static_cast<int>(level_row);
                const double a = level_col - j, b = level_row - i;
                const std::size_t node = static_cast<std::size_t>(i) * grid.cols + j;
                z = bilinear_cell(grid.data + node, grid.cols, a, b);
                if (!std::isnan(z)) {
                    const double row = row_of(z);
                    s.row = row;
                    s.valid = true;
                    if constexpr (Shades) {
                        if (!(row > fills_below)) {
                            if (shade_levels) {
                                s.shade = shade_value(bilinear_cell(shade_levels->level(k).data + node, grid.cols, a, b));
                            } else if (shade_computed) {
                                s.shade = shade_value(shade_.cell(k, i, j, a, b));
                            }
                        }
                    }
                    continue;
                }
                note_nodata(step);
            } else if (c >= -2.0 && r >= -2.0 && c <= last_col && r <= last_row) {
                z = bilinear_edge(grid, level_col, level_row);
                if (!std::isnan(z)) {
                    s.row = row_of(z);
                    s.valid = true;
                    continue;
                }
                // NaN within the level's extent is nodata; beyond it (up to 2 cells out) there is no terrain.
                if (level_col >= -0.5 && level_row >= -0.5 && level_col <= grid.cols - 0.5 &&
                    level_row <= grid.rows - 0.5) {
                    note_nodata(step);
                }
            } else {
                s.exit_row = infinity;  // off the DEM, and so is all beyond it
            }
            s.row = infinity;
            s.valid = false;
        }
    }

    // The terrain at any distance d (between the schedule's steps), its shade unread.
    TerrainSample evaluate(double d) {
        const ScheduleStep step = schedule_.step(d);
        TerrainSample s;
        evaluate_block<false>(&step, 1, &s, 0.0);
        return s;
    }

    // Whether a sample `s` without terrain (its level coordinates set) read nodata, as evaluate_block
    // tells it: within the DEM's frame (up to 2 cells out) and its level's grid; beyond either, the line
    // of sight has left the DEM (a coarse level's grid may reach cells past it).
    bool read_nodata(const TerrainSample& s) const {
        const int k = s.level;
        const Grid& grid = dem_.level(k);
        const double c = (s.level_col + schedule_.origin_col[k]) / schedule_.level_scale[k] + schedule_.level_offset[k];
        const double r = (s.level_row + schedule_.origin_row[k]) / schedule_.level_scale[k] + schedule_.level_offset[k];
        return c >= -2.0 && r >= -2.0 && c <= extent_.last_col && r <= extent_.last_row && s.level_col >= -0.5 &&
               s.level_row >= -0.5 && s.level_col <= grid.cols - 0.5 && s.level_row <= grid.rows - 0.5;
    }

    // Starts a column: no nodata crossed yet.
    void start_column() { gap_row = std::numeric_limits<double>::infinity(); }

    double samples() const { return samples_; }

    // The highest row (smallest row number) that terrain hidden by nodata the column crossed could reach.
    double gap_row = std::numeric_limits<double>::infinity();

private:
    // A sample at `step` read nodata: what the nodata hides may be as high as the nodata height (the
    // highest known height within the view wedge, Scene::nodata_top), anywhere from the step before (at
    // most the level's longest step nearer) to this one.
    void note_nodata(const ScheduleStep& step) {
        if (std::isnan(scene_.nodata_top)) return;
        const Options& options = *scene_.options;
        const double longest = options.max_step_cells * options.cell_size * std::ldexp(1.0, step.level);
        const double from = std::max(step.distance - longest, schedule_.first());
        gap_row = std::min(gap_row, row_bound(projection_, scene_.nodata_top, std::min(from, step.distance), step.distance));
    }

    const Scene& scene_;
    const DistanceSchedule& schedule_;
    const Pyramid& dem_;
    const ColumnPath& path_;
    const ColumnProjection& projection_;
    const ColumnBound& bound_;
    const LevelExtent& extent_;
    const ShadeSource shade_;
    double samples_ = 0.0;
};

}  // namespace perspective::internal
