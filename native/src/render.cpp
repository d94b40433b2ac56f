// Ray marching along each image column and the front-to-back fill.
//
// Each image column is one azimuth (the shot is horizontal). Along it the DEM
// is read at growing distances; each sample projects by the collinearity
// equations to a continuous image row, and the rows between the current
// horizon of the column and the new sample are filled front to back, with the
// distance and shade interpolated along the segment between consecutive
// samples, so that no row is left empty between them.
//
// The distances do not depend on the column, so they and what goes with them
// (1/d, the curvature drop, the lattice knot, the level of detail) are
// computed once a render. A column evaluates them a block at a time; while
// it is quiet (nothing it reads can fill a row), a block whose terrain the
// DEM's max levels show to be hidden is skipped but for its last sample, and
// the column stops once nothing ahead can show. A sampled crest close below
// the skyline is located between its neighbours only where the max levels let
// it rise above the skyline. Columns are rendered in tiles of neighbours, which
// read the same DEM cells, and written out in blocks (the mask, where the
// classes are wanted, from the classes). The calling thread renders tiles too,
// as its caches hold the inputs, and reports progress between its columns.
#include "perspective/render.hpp"

#include "ramp.hpp"
#include "transpose.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <functional>
#include <limits>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace perspective {
namespace {

constexpr double infinity = std::numeric_limits<double>::infinity();
constexpr double inverse_golden = 0.6180339887498949;  // 1 / phi
constexpr int golden_iterations = 16;                  // shrinks a bracket to 0.618^16 = 5e-4 of its width (bisection: 2e-5)
constexpr double refine_margin_rows = 2.0;             // crests this close below the skyline are refined too
constexpr int columns_per_task = 32;                   // columns a worker renders before writing them out
constexpr int tasks_per_claim = 4;                     // tasks a worker takes at a time, at most: 128 adjacent columns,
                                                       // so that workers rarely write the same cache lines of a row
                                                       // (claims shrink to one task near the end, for the balance)
constexpr std::size_t cache_line = 64;                 // bytes
constexpr int max_levels = 12;                         // levels of detail at most (2^11 cells a node)
constexpr int short_run_rows = 3;                      // fills of at most this many rows take a single plain loop
constexpr int block_steps = 16;                        // samples a column evaluates at a time
constexpr int max_skip_blocks = 64;                    // blocks a hidden stretch skips at once, at most
constexpr int max_surface_pieces = 8;                  // cells of a path the exact tests (hidden, crest) walk at most
constexpr std::size_t max_table_steps = 1 << 20;       // longer schedules are generated per column, not kept

// What the exact hidden test found of the surface along a stretch of a column.
enum class Surface {
    Below,    // below the row tested, all along
    Above,    // above it (or within rounding of it) somewhere
    Unknown,  // not tested: too many cells, off the level's interior, or nodata
};

// One terrain sample along a column.
struct Sample {
    double distance = 0.0;        // map distance from the observer, metres
    double row = infinity;        // continuous image row it projects to; +inf when there is no terrain
    double col_at = 0.0;          // where it lies on the grid of its level of detail
    double row_at = 0.0;
    int level = 0;                // level of detail it was read from
    double exit_row = -infinity;  // the march stops here once the skyline is at or above this row (see done())
    double shade = -1.0;          // brightness, read on first use; -1 until then
    bool valid = false;           // terrain was found there
};

// One distance of the march and what any column needs of it there. The
// distances do not depend on the azimuth, so they are computed once a render.
struct Step {
    double distance = 0.0;  // map distance from the observer, metres
    double inverse = 0.0;   // 1 / distance
    double drop = 0.0;      // curvature drop at the distance, (1 - k) d^2 / 2R, metres
    double fraction = 0.0;  // where the distance lies between lattice knots `knot` and `knot + 1`, 0 to 1
    int knot = 0;           // the lattice knot at or before the distance
    int level = 0;          // level of detail read there
};

// Distance from which level of detail k (cells 2^k times the DEM's) serves:
// where its cell is no wider than lod_pixels footprints of a pixel, d * pixel_angle.
double level_start(const Options& options, double pixel_angle, int k) {
    return k == 0 ? 0.0 : options.cell_size * std::ldexp(1.0, k) / (options.lod_pixels * pixel_angle);
}

// The levels of detail a render can read: those serving within the reach.
int levels_within_reach(const Options& options, const Camera& camera) {
    if (!options.level_of_detail) return 1;
    const double pixel_angle = camera.pixel_mm() / camera.focal_length_mm;
    int levels = 1;
    while (levels < max_levels && level_start(options, pixel_angle, levels) <= options.max_distance) ++levels;
    return levels;
}

// The distances sampled along every column, and the levels of detail and
// longest steps that go with them.
class Sampling {
public:
    Sampling(const Options& options, const Camera& camera, const FrameMap& map, int levels)
        : options_(options) {
        drop_factor = options.curvature ? (1.0 - options.refraction) / (2.0 * options.earth_radius) : 0.0;
        const double pixel_angle = camera.pixel_mm() / camera.focal_length_mm;
        growth_ = std::max(options.growth_pixels * pixel_angle, options.min_growth);
        level_count = levels;
        for (int k = 0; k < levels; ++k) {
            const double size = std::ldexp(1.0, k);
            level_scale[k] = 1.0 / size;
            level_offset[k] = 0.5 * (size - 1.0);
            level_max_step_[k] = options.max_step_cells * options.cell_size * size;
            level_from_[k] = level_start(options, pixel_angle, k);
        }
        min_step = std::min(options.min_step, level_max_step_[0]);
        knot_step = map.step;
        inverse_knot_step = 1.0 / knot_step;
        segments = std::max(1, static_cast<int>(std::ceil(options.max_distance / knot_step)));
        knots = segments + 2;
        double d = first();
        std::size_t count = 1;
        while (d < options.max_distance && count <= max_table_steps) {
            d = after(d);
            ++count;
        }
        if (count <= max_table_steps) {
            table.reserve(count);
            d = first();
            table.push_back(step(d));
            while (d < options.max_distance) {
                d = after(d);
                table.push_back(step(d));
            }
        }
    }

    // The first distance of every column.
    double first() const { return std::min(min_step, options_.max_distance); }

    // The distance after `d`: the paper's growing step, growth * d, between
    // min_step and the longest step of the level read at d; the reach is the last.
    double after(double d) const {
        const double longest = level_max_step_[level_at(d)];
        double step = longest;
        if (options_.schedule == Schedule::Exponential) step = std::clamp(growth_ * d, min_step, longest);
        return std::min(d + step, options_.max_distance);
    }

    int level_at(double d) const {
        int k = 0;
        while (k + 1 < level_count && d >= level_from_[k + 1]) ++k;
        return k;
    }

    Step step(double d) const {
        Step s;
        s.distance = d;
        s.inverse = 1.0 / d;
        s.drop = drop_factor * d * d;
        const double g = d * inverse_knot_step;
        s.knot = g < knots - 2 ? static_cast<int>(g) : knots - 2;  // compared before the cast: g may be huge
        s.fraction = g - s.knot;
        s.level = level_at(d);
        return s;
    }

    double drop_factor = 0.0;        // (1 - k) / 2R, or 0 without curvature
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
    std::vector<Step> table;         // every step in order, or empty when there are over max_table_steps

private:
    const Options& options_;
    double growth_ = 0.0;
    double level_max_step_[max_levels] = {};
    double level_from_[max_levels] = {};
};

// floor(v) for a finite grid coordinate v, clamped to +-1e9 first (a coordinate may lie anywhere the
// frame map says, far off the DEM): with the clamp the int cast is defined, and it is cheaper than
// std::floor, a library call without SSE4.1.
double node_floor(double v) {
    const double clamped = std::clamp(v, -1e9, 1e9);
    const double truncated = static_cast<double>(static_cast<int>(clamped));
    return truncated > clamped ? truncated - 1.0 : truncated;
}

// Upper bound of tan(elevation) over map distances t in [a, b] of terrain no
// higher than `rise` above the eye: the maximum of e(t) = rise / t - c t, with
// c = (1 - k) / 2R. For rise >= 0, e decreases, so the bound is e(a); for
// rise < 0, e peaks at t* = sqrt(-rise / c), clamped to [a, b].
double elevation_bound(double rise, double c, double a, double b) {
    double t = a;
    if (rise < 0.0) t = std::clamp(c > 0.0 ? std::sqrt(-rise / c) : b, a, b);
    return rise / t - c * t;
}

// Output buffers for one task's columns: column-major, so that a column's
// rows are contiguous while it renders; written out row by row afterwards.
struct Tile {
    std::vector<std::uint8_t> view;
    std::vector<float> distance;
    std::vector<std::uint8_t> classes;
    std::vector<std::uint8_t> mask;
    std::vector<int> columns;  // image column of each tile column
};

// Everything shared by the workers of one render, read-only while they run.
struct Scene {
    const Pyramid* dem = nullptr;     // mean levels of the DEM
    const Pyramid* shade = nullptr;   // mean levels of the hillshade, or null when no view is wanted
    const Pyramid* highest = nullptr; // max levels of the DEM, or null with neither early exit nor crest refinement
    const FrameMap* map = nullptr;
    const Camera* camera = nullptr;
    const Options* options = nullptr;
    const Outputs* outputs = nullptr;
    const Sampling* sampling = nullptr;
    double eye = 0.0;                 // eye height, metres
    double nodata_top = NAN;          // the highest known height when the DEM has nodata; NaN when it has none
    int frame_cols = 0;               // level-0 extent of the frame the levels lie in: columns and rows
    int frame_rows = 0;
    // Max levels built over level 0 alone, where the levels are read apart: level 0's grid starts at
    // frame node (highest_row0, highest_col0), and they bound only reads of level 0 inside it.
    bool highest_level0_only = false;
    int highest_col0 = 0;
    int highest_row0 = 0;
};

class ColumnRenderer {
public:
    explicit ColumnRenderer(const Scene& scene)
        : scene_(scene), dem_(*scene.dem), camera_(*scene.camera), options_(*scene.options),
          sampling_(*scene.sampling) {
        half_height_ = 0.5 * camera_.image_height;
        const double top_angle = std::atan(half_height_ * camera_.pixel_mm() / camera_.focal_length_mm);
        for (int g = 0; g + 1 < distance_classes; ++g) sky_tan_[g] = std::tan((g + 1) * top_angle / distance_classes);
        last_col_ = scene.frame_cols + 1.0;
        last_row_ = scene.frame_rows + 1.0;
        for (int k = 0; k < dem_.levels(); ++k) {
            inner_col_[k] = dem_.level(k).cols - 1.0;
            inner_row_[k] = dem_.level(k).rows - 1.0;
        }
        quiet_margin_ = options_.refine_peaks ? refine_margin_rows : 0.0;
        skips_ = options_.early_exit && scene.highest;
        knot_col_.resize(sampling_.knots);
        knot_row_.resize(sampling_.knots);
        bound_.assign(sampling_.segments, -infinity);  // set per column with skips (bound_heights)
        group_tangent_.resize(sampling_.segments);
        for (int side = 0; side < 2; ++side) {
            outer_col_[side].resize(sampling_.knots);
            outer_row_[side].resize(sampling_.knots);
        }
        // Neighbouring columns share their early-exit bound in groups whose azimuths span a cell at the reach.
        const double spread = camera_.pixel_mm() / camera_.focal_length_mm * options_.max_distance;
        group_columns_ = static_cast<int>(std::clamp(options_.cell_size / spread, 1.0, double{columns_per_task}));
        block_.resize(block_steps + 2);
        if (sampling_.table.empty()) own_steps_.resize(block_steps);
        const int rows = camera_.image_height;
        if (scene.outputs->view) tile_.view.resize(static_cast<std::size_t>(columns_per_task) * rows);
        if (scene.outputs->distance) tile_.distance.resize(static_cast<std::size_t>(columns_per_task) * rows);
        if (scene.outputs->classes) tile_.classes.resize(static_cast<std::size_t>(columns_per_task) * rows);
        // The mask is 0 exactly where the classes are gap_class, so with the classes it is written from them.
        if (scene.outputs->mask && !scene.outputs->classes) {
            tile_.mask.resize(static_cast<std::size_t>(columns_per_task) * rows);
        }
        planes_ = (scene.outputs->view ? 1 : 0) | (scene.outputs->distance ? 2 : 0) | (scene.outputs->classes ? 4 : 0);
    }

    // Renders `columns` into the tile, then writes the tile into the outputs.
    // Calls `after_column` (if any) after each column; stops between columns
    // once `stop` is set, leaving the outputs unwritten.
    void run(const std::vector<int>& columns, const std::atomic<bool>& stop,
             const std::function<void()>& after_column = {}) {
        tile_.columns = columns;
        const int n = static_cast<int>(columns.size());
        for (int k = 0; k < n; ++k) {
            if (stop.load(std::memory_order_relaxed)) return;
            if (skips_ && k % group_columns_ == 0) {
                const int last = std::min(n, k + group_columns_) - 1;
                group_bounded_ = last > k && columns[last] - columns[k] == last - k && bound_group(columns[k], columns[last]);
            }
            render_column(columns[k], k);
            if (after_column) after_column();
        }
        write_out();
    }

    double samples() const { return samples_; }

private:
    void render_column(int column, int slot) {
        slot_ = slot;
        const std::size_t base = static_cast<std::size_t>(slot) * camera_.image_height;
        view_column_ = tile_.view.empty() ? nullptr : tile_.view.data() + base;
        distance_column_ = tile_.distance.empty() ? nullptr : tile_.distance.data() + base;
        classes_column_ = tile_.classes.empty() ? nullptr : tile_.classes.data() + base;
        mask_column_ = tile_.mask.empty() ? nullptr : tile_.mask.data() + base;
        const double theta = camera_.column_angle(column);
        const double azimuth = camera_.azimuth + theta;
        sin_az_ = std::sin(azimuth);
        cos_az_ = std::cos(azimuth);
        scale_ = camera_.row_scale(column);
        sky_reach_ = camera_.column_reach(column);
        horizon_ = camera_.image_height;
        skyline_ = camera_.image_height;  // terrain below the image's bottom edge can neither show nor stop the march
        skyline_distance_ = NAN;
        if (scene_.outputs->profile) {
            profile_distance_ = &scene_.outputs->profile->distance[column];
            profile_tangent_ = &scene_.outputs->profile->tangent[column];
            profile_distance_->clear();
            profile_tangent_->clear();
        }
        class_hint_ = 0;
        gap_row_ = infinity;
        place_knots(sin_az_, cos_az_, knot_col_, knot_row_);
        if (skips_) bound_heights();
        march();
        finish_column(column);
    }

    // DEM positions at every lattice step along the column's azimuth; between
    // them the position is linear in distance (the lattice is bilinear, so
    // this errs by less than the lattice itself: under a millimetre).
    void place_knots(double sin_az, double cos_az, std::vector<double>& cols, std::vector<double>& rows) const {
        for (int m = 0; m < sampling_.knots; ++m) {
            const double d = m * sampling_.knot_step;
            double c, r;
            if (scene_.map->locate(d * sin_az, d * cos_az, c, r)) {
                cols[m] = c;
                rows[m] = r;
            } else {
                cols[m] = rows[m] = NAN;
            }
        }
    }

    // Tangents of the highest elevation that terrain from the start of each lattice segment to the
    // reach can show at, shared by the tile's columns first..last (neighbours, so that their azimuths
    // span a cell or less at the reach): the box of each segment around both outer columns' knots,
    // widened by a cell for the paths between them (bowed from the chord by millimetres) and by what
    // a read at the segment's level of detail can reach. False, leaving them unset, where an outer
    // column's knot lies off the frame map.
    bool bound_group(int first, int last) {
        const int outer[2] = {first, last};
        for (int side = 0; side < 2; ++side) {
            const double azimuth = camera_.azimuth + camera_.column_angle(outer[side]);
            place_knots(std::sin(azimuth), std::cos(azimuth), outer_col_[side], outer_row_[side]);
        }
        double suffix = -infinity;
        for (int m = sampling_.segments - 1; m >= 0; --m) {
            const double top = segment_top(m, outer_col_, outer_row_, 2, 1.0);
            if (std::isnan(top)) return false;
            if (top > -infinity) suffix = std::max(suffix, segment_tangent(m, top));
            group_tangent_[m] = suffix;
        }
        return true;
    }

    // The highest value of the max levels over the box of lattice segment m around both its knots in each
    // of `sides` knot tables, widened by `widen` level-0 cells and (highest_in_box) by what a read at the
    // segment's level of detail can reach; -inf off the DEM; NaN where one of those knots is off the frame map.
    double segment_top(int m, const std::vector<double>* cols, const std::vector<double>* rows, int sides,
                       double widen) const {
        double col_min = infinity, col_max = -infinity, row_min = infinity, row_max = -infinity;
        for (int side = 0; side < sides; ++side) {
            for (int knot = m; knot <= m + 1; ++knot) {
                const double c = cols[side][knot], r = rows[side][knot];
                if (!(std::isfinite(c) && std::isfinite(r))) return NAN;
                col_min = std::min(col_min, c);
                col_max = std::max(col_max, c);
                row_min = std::min(row_min, r);
                row_max = std::max(row_max, r);
            }
        }
        return highest_in_box(col_min - widen, col_max + widen, row_min - widen, row_max + widen,
                              sampling_.level_at(segment_end(m)));
    }

    // Where lattice segment m ends: a knot step on from its start, or the reach.
    double segment_end(int m) const { return std::min((m + 1) * sampling_.knot_step, options_.max_distance); }

    // The highest tangent of elevation that terrain no higher than `top` can show at in lattice segment m.
    double segment_tangent(int m, double top) const {
        const double a = m * sampling_.knot_step;
        return elevation_bound(top - scene_.eye, sampling_.drop_factor, std::max(a, sampling_.min_step), segment_end(m));
    }

    // bound_[m]: the highest image row (the smallest row number) that any
    // terrain between the start of segment m and the reach could show at, from
    // the max levels of the DEM over the box of each segment (highest_in_box),
    // or from the column's group (bound_group); +inf when there is none.
    void bound_heights() {
        if (group_bounded_) {
            for (int m = 0; m < sampling_.segments; ++m) bound_[m] = half_height_ - scale_ * group_tangent_[m];
            return;
        }
        double suffix = -infinity;
        for (int m = sampling_.segments - 1; m >= 0; --m) {
            const double top = segment_top(m, &knot_col_, &knot_row_, 1, 0.0);  // NaN (off the frame map) adds nothing
            if (top > -infinity) suffix = std::max(suffix, segment_tangent(m, top));
            bound_[m] = half_height_ - scale_ * suffix;
        }
    }

    // The highest value of max level k over its blocks (j0..j1, i0..i1), as
    // far as they lie on the level; -inf when none does, or all are nodata.
    double highest_blocks(int k, int j0, int j1, int i0, int i1) const {
        const Grid& grid = scene_.highest->level(k);
        j0 = std::max(j0, 0);
        i0 = std::max(i0, 0);
        j1 = std::min(j1, grid.cols - 1);
        i1 = std::min(i1, grid.rows - 1);
        double top = -infinity;
        for (int i = i0; i <= i1; ++i) {
            for (int j = j0; j <= j1; ++j) top = std::max(top, static_cast<double>(grid.at(i, j)));
        }
        return top;
    }

    // The samples of the column's schedule are evaluated a block at a time
    // into block_, which holds schedule entries first_ to first_ + count_ - 1.
    Sample& at(long index) { return block_[static_cast<std::size_t>(index - first_)]; }

    // Makes schedule entry `index` (one past those held) available, keeping
    // the two before it, and returns `index`. When `quiet_row` is finite, the
    // block of entries from `index` on is skipped if no terrain over it can
    // project above that row (as no entry of it could then fill or refine
    // anything): only its last entry is evaluated, and its index returned.
    // Where the exact test finds only the block's first entries hidden, all
    // of them but the last are skipped in the same way.
    long ensure(long index, double quiet_row = infinity) {
        if (index < first_ + count_) return index;
        const Step* steps = nullptr;
        int fresh = 0;
        if (!sampling_.table.empty()) {
            const std::size_t start = static_cast<std::size_t>(index);
            fresh = static_cast<int>(std::min<std::size_t>(block_steps, sampling_.table.size() - start));
            steps = sampling_.table.data() + start;
        } else {
            // No table (a schedule too long to keep): generate the next block from the last distance.
            while (fresh < block_steps && !(cursor_ >= options_.max_distance)) {
                cursor_ = cursor_ < 0.0 ? sampling_.first() : sampling_.after(cursor_);
                own_steps_[fresh++] = sampling_.step(cursor_);
            }
            steps = own_steps_.data();
        }
        if (fresh > 1 && count_ > 0 && quiet_row < infinity) {
            const Step before = sampling_.table.empty() ? sampling_.step(at(index - 1).distance) : sampling_.table[index - 1];
            // With the table, a run of skip_blocks_ blocks is tried first (as near the observer, where
            // the path stays in one cell for many blocks). A hidden run doubles it, and so does a hidden
            // block once it is back at one; a run that is not hidden quarters it, and a block that is
            // not resets it.
            int skip = fresh;
            if (!sampling_.table.empty() && skip_blocks_ > 1) {
                const long longest = static_cast<long>(sampling_.table.size()) - index;
                const int run = static_cast<int>(std::min<long>(static_cast<long>(skip_blocks_) * block_steps, longest));
                if (run > fresh && hidden(before, sampling_.table[index + run - 1], quiet_row)) {
                    skip = run;
                } else {
                    skip_blocks_ = std::max(1, skip_blocks_ / 4);
                }
            }
            double clear = -infinity;
            if (skip > fresh || hidden(before, steps[fresh - 1], quiet_row, &clear)) {
                if (skip > fresh || skip_blocks_ == 1) skip_blocks_ = std::min(2 * skip_blocks_, max_skip_blocks);
                const Step* const last = skip > fresh ? sampling_.table.data() + index + skip - 1 : steps + fresh - 1;
                return hold(index + skip - 1, last, 1);
            }
            skip_blocks_ = 1;
            // The entries up to `clear` are hidden too: the block is evaluated from the last of them on,
            // which stands in for those before it, as a skipped block's last entry does.
            int hidden_entries = 0;
            while (hidden_entries < fresh && steps[hidden_entries].distance <= clear) ++hidden_entries;
            if (hidden_entries > 1) {
                const int from = hidden_entries - 1;
                return hold(index + from, steps + from, fresh - from);
            }
        }
        const int keep = std::min(count_, 2);
        std::copy(block_.begin() + (count_ - keep), block_.begin() + count_, block_.begin());
        first_ += count_ - keep;
        count_ = keep;
        evaluate_block(steps, fresh, block_.data() + count_);
        count_ += fresh;
        return index;
    }

    // Makes schedule entries index .. index + count - 1, evaluated from their steps `from` on, the only
    // ones held (as a skip leaves them: those before are dropped), and returns `index`.
    long hold(long index, const Step* from, int count) {
        evaluate_block(from, count, block_.data());
        first_ = index;
        count_ = count;
        return index;
    }

    // DEM position of the column at distance d, linear between knots.
    void position(const Step& step, double& col, double& row) const { position(step.knot, step.fraction, col, row); }

    // The same, `fraction` of the way from knot m to knot m + 1.
    void position(int m, double fraction, double& col, double& row) const {
        col = knot_col_[m] + fraction * (knot_col_[m + 1] - knot_col_[m]);
        row = knot_row_[m] + fraction * (knot_row_[m + 1] - knot_row_[m]);
    }

    // True when no terrain the column reads between steps `start` and `end`
    // can project above image row `quiet_row`: the max levels bound the
    // heights over the box that holds the column's path there (its ends and
    // the knots between), widened by the nodes a bilinear read at the level
    // of detail there can reach; elevation_bound bounds the elevation.
    // When false, `clear_to` (if given) is the distance up to which the exact
    // test found the surface below that row (start.distance if none).
    bool hidden(const Step& start, const Step& end, double quiet_row, double* clear_to = nullptr) const {
        double c0, r0, c1, r1;
        position(start, c0, r0);
        position(end, c1, r1);
        if (clear_to) *clear_to = start.distance;
        if (start.level == end.level) {
            // Where the exact test can decide, the box's bound (never below the surface) adds nothing.
            const Surface surface = surface_below(start, end, c0, r0, c1, r1, quiet_row, clear_to);
            if (surface != Surface::Unknown) return surface == Surface::Below;
        }
        double col_min = std::min(c0, c1), col_max = std::max(c0, c1);
        double row_min = std::min(r0, r1), row_max = std::max(r0, r1);
        for (int m = start.knot + 1; m <= end.knot; ++m) {
            col_min = std::min(col_min, knot_col_[m]);
            col_max = std::max(col_max, knot_col_[m]);
            row_min = std::min(row_min, knot_row_[m]);
            row_max = std::max(row_max, knot_row_[m]);
        }
        if (!(std::isfinite(col_min) && std::isfinite(col_max) && std::isfinite(row_min) && std::isfinite(row_max))) {
            return false;
        }
        const double top = highest_in_box(col_min, col_max, row_min, row_max, end.level);
        return top == -infinity || highest_row(top, start.distance, end.distance) > quiet_row;
    }

    // Where the surface that the samples read (the bilinear one of level start.level) lies against image
    // row `quiet_row` along the column's path from `start` (DEM position c0, r0) to `end` (c1, r1):
    // within a cell and a lattice segment the path is straight, so its height is quadratic in the
    // distance, and so is the test, checked at the ends and the vertex. Unknown where the path crosses
    // max_surface_pieces cells or more, leaves the frame map or the level's interior, or meets nodata.
    // `clear` (if given) is moved on to the end of each stretch walked that is below.
    Surface surface_below(const Step& start, const Step& end, double c0, double r0, double c1, double r1,
                          double quiet_row, double* clear) const {
        if (!(pieces_between(start, end, c0, r0, c1, r1) <= max_surface_pieces)) return Surface::Unknown;
        // Row > quiet_row where (z - eye - c d^2) / d < e, e = (H/2 - quiet_row) / scale: the height less
        // the eye, the curvature drop and e d must stay below 0, with a margin for rounding (the samples
        // compute the same heights in another order).
        const double e = (half_height_ - quiet_row) / scale_;
        const double margin = -1e-6 * (1.0 + std::abs(scene_.eye) + std::abs(e) * end.distance);
        return walk_path(start, end, [&](double da, double w, double f0, double f1, double f2) {
            // q(u) - e (da + u) = g0 + g1 u + f2 u^2, highest at an end or at the vertex.
            const double g0 = f0 - e * da, g1 = f1 - e;
            double highest = std::max(g0, g0 + w * (g1 + w * f2));
            if (f2 < 0.0) {
                const double vertex = -g1 / (2.0 * f2);
                if (vertex > 0.0 && vertex < w) highest = std::max(highest, g0 + vertex * (g1 + vertex * f2));
            }
            if (!(highest < margin)) return false;
            if (clear) *clear = da + w;
            return true;
        });
    }

    // walk_cells over the lattice segments from `start` to `end` (of one level of detail), spending
    // max_surface_pieces pieces at most.
    template <typename Piece>
    Surface walk_path(const Step& start, const Step& end, Piece&& piece) const {
        int pieces = max_surface_pieces;
        for (int m = start.knot; m <= end.knot; ++m) {
            const double d0 = std::max(start.distance, m * sampling_.knot_step);
            const double d1 = m == end.knot ? end.distance : std::min(end.distance, (m + 1) * sampling_.knot_step);
            if (!(d1 > d0)) continue;
            const Surface surface = walk_cells(m, d0, d1, start.level, pieces, piece);
            if (surface != Surface::Below) return surface;
        }
        return Surface::Below;
    }

    // The column's path through the cells of level k over distances [d0, d1] of lattice segment m, one
    // stretch in one cell at a time: piece(da, w, f0, f1, f2) gets the stretch [da, da + w] and the
    // surface height there less the eye and the curvature drop, q(u) = f0 + f1 u + f2 u^2 at distance
    // da + u (the path is straight in a lattice segment, so the bilinear height is quadratic along it).
    // Unknown when the segment's knots are off the frame map, a stretch leaves the level's interior or
    // meets nodata, or `pieces` run out; Above as soon as piece returns false; Below once every stretch
    // is walked.
    template <typename Piece>
    Surface walk_cells(int m, double d0, double d1, int k, int& pieces, Piece&& piece) const {
        const double scale = sampling_.level_scale[k], offset = sampling_.level_offset[k];
        const double origin_col = sampling_.origin_col[k], origin_row = sampling_.origin_row[k];
        const auto at_level = [&](double d, double& c, double& r) {
            position(m, d * sampling_.inverse_knot_step - m, c, r);
            c = (c - offset) * scale - origin_col;
            r = (r - offset) * scale - origin_row;
        };
        double c0, r0, c1, r1;
        at_level(d0, c0, r0);
        at_level(d1, c1, r1);
        if (!(std::isfinite(c0) && std::isfinite(r0) && std::isfinite(c1) && std::isfinite(r1))) return Surface::Unknown;
        const double length = d1 - d0;
        const double vc = (c1 - c0) / length, vr = (r1 - r0) / length;  // level cells per metre
        // Distances (from d0) of the next column and row lines the path crosses, and between lines.
        const auto first_line = [&](double v, double p) {
            if (v > 0.0) return (node_floor(p) + 1.0 - p) / v;
            if (v < 0.0) return (-node_floor(-p) - 1.0 - p) / v;
            return infinity;
        };
        double next_c = first_line(vc, c0), next_r = first_line(vr, r0);
        const double every_c = vc != 0.0 ? 1.0 / std::abs(vc) : infinity;
        const double every_r = vr != 0.0 ? 1.0 / std::abs(vr) : infinity;
        const Grid& grid = dem_.level(k);
        const double curve = sampling_.drop_factor, eye = scene_.eye;
        double u = 0.0;
        while (u < length) {
            if (--pieces < 0) return Surface::Unknown;
            const double next = std::min({next_c, next_r, length});
            const double middle = 0.5 * (u + next);
            const double cm = c0 + vc * middle, rm = r0 + vr * middle;
            if (!(cm >= 0.0 && rm >= 0.0 && cm < inner_col_[k] && rm < inner_row_[k])) return Surface::Unknown;
            const int j = static_cast<int>(cm), i = static_cast<int>(rm);
            const float* p = grid.data + static_cast<std::size_t>(i) * grid.cols + j;
            const double z00 = p[0], z01 = p[1], z10 = p[grid.cols], z11 = p[grid.cols + 1];
            if (std::isnan(z00 + z01 + z10 + z11)) return Surface::Unknown;
            // z along the piece: z = z00 + a (z01 - z00) + b (z10 - z00) + a b x, with a, b linear in u.
            const double a = c0 + vc * u - j, b = r0 + vr * u - i, x = z00 - z01 - z10 + z11;
            const double dz_a = z01 - z00, dz_b = z10 - z00, da = d0 + u;
            const double z = z00 + a * dz_a + b * dz_b + a * b * x;
            const double f0 = z - eye - curve * da * da;
            const double f1 = vc * dz_a + vr * dz_b + (a * vr + b * vc) * x - 2.0 * curve * da;
            const double f2 = vc * vr * x - curve;
            if (!piece(da, next - u, f0, f1, f2)) return Surface::Above;
            if (next == next_c) next_c += every_c;
            if (next == next_r) next_r += every_r;
            u = next;
        }
        return Surface::Below;
    }

    // The pieces that walk_cells would take from `start` (DEM position c0, r0) to `end` (c1, r1) at
    // level k: the cell lines the path crosses, and the lattice knots, plus one; +inf where a position
    // is unknown (off the frame map).
    double pieces_between(const Step& start, const Step& end, double c0, double r0, double c1, double r1) const {
        if (!(std::isfinite(c0) && std::isfinite(r0) && std::isfinite(c1) && std::isfinite(r1))) return infinity;
        const int k = start.level;
        const double scale = sampling_.level_scale[k], offset = sampling_.level_offset[k];
        const double oc = sampling_.origin_col[k], orow = sampling_.origin_row[k];
        return std::abs(node_floor((c1 - offset) * scale - oc) - node_floor((c0 - offset) * scale - oc)) +
               std::abs(node_floor((r1 - offset) * scale - orow) - node_floor((r0 - offset) * scale - orow)) +
               (end.knot - start.knot) + 1.0;
    }

    // Where between map distances a < b the surface along the column rises highest in the image, from
    // walk_cells: the greatest tangent of the elevation, q(u) / d, over each stretch lies at one of its
    // ends or where d^2 = da^2 + (f0 - f1 da) / f2 (there its derivative is 0). False where the walk
    // cannot decide, or a and b read different levels of detail.
    bool highest_between(double a, double b, double& best) const {
        const Step start = sampling_.step(a), end = sampling_.step(b);
        if (start.level != end.level) return false;
        double c0, r0, c1, r1;
        position(start, c0, r0);
        position(end, c1, r1);
        if (!(pieces_between(start, end, c0, r0, c1, r1) <= max_surface_pieces)) return false;
        double highest = -infinity;
        const auto piece = [&](double da, double w, double f0, double f1, double f2) {
            const auto consider = [&](double u) {
                const double tangent = (f0 + u * (f1 + u * f2)) / (da + u);
                if (tangent > highest) {
                    highest = tangent;
                    best = da + u;
                }
            };
            consider(0.0);
            consider(w);
            if (f2 != 0.0) {
                const double square = da * da + (f0 - f1 * da) / f2;
                if (square > 0.0) {
                    const double u = std::sqrt(square) - da;
                    if (u > 0.0 && u < w) consider(u);
                }
            }
            return true;
        };
        return walk_path(start, end, piece) != Surface::Unknown && highest > -infinity;
    }

    // The highest value of the max levels over the level-0 box [col_min, col_max] x [row_min, row_max],
    // widened by the nodes that a bilinear read at level of detail `level` can reach from inside it;
    // -inf when the box lies off the DEM or holds only nodata.
    double highest_in_box(double col_min, double col_max, double row_min, double row_max, int level) const {
        const Pyramid& highest = *scene_.highest;
        const Grid& base = highest.level(0);
        if (scene_.highest_level0_only) {
            // Bounds only level 0's reads, and only inside its grid: elsewhere nothing is known.
            if (level > 0) return infinity;
            col_min -= scene_.highest_col0;
            col_max -= scene_.highest_col0;
            row_min -= scene_.highest_row0;
            row_max -= scene_.highest_row0;
            if (!(node_floor(col_min) >= 0.0 && node_floor(row_min) >= 0.0 && node_floor(col_max) + 1.0 <= base.cols - 1.0 &&
                  node_floor(row_max) + 1.0 <= base.rows - 1.0)) {
                return infinity;
            }
        }
        // Level-0 nodes a read can touch: the two around each coordinate, or 2^(L+1) each way at level L.
        const double reach_nodes = level > 0 ? std::ldexp(1.0, level + 1) : 0.0;
        const double lo_col = std::max(0.0, node_floor(col_min - reach_nodes));
        const double hi_col = std::min(base.cols - 1.0, node_floor(col_max + reach_nodes) + 1.0);
        const double lo_row = std::max(0.0, node_floor(row_min - reach_nodes));
        const double hi_row = std::min(base.rows - 1.0, node_floor(row_max + reach_nodes) + 1.0);
        if (!(lo_col <= hi_col && lo_row <= hi_row)) return -infinity;
        const int j0 = static_cast<int>(lo_col), j1 = static_cast<int>(hi_col);
        const int i0 = static_cast<int>(lo_row), i1 = static_cast<int>(hi_row);
        // The finest level whose blocks cover the box three or fewer to a side.
        int k = 0;
        while (k + 1 < highest.levels() && std::max(j1 - j0, i1 - i0) >= (2 << k)) ++k;
        return highest_blocks(k, j0 >> k, j1 >> k, i0 >> k, i1 >> k);
    }

    // The highest image row (smallest row number) that terrain no higher than `top` can project to
    // between map distances a and b (elevation_bound bounds its elevation there).
    double highest_row(double top, double a, double b) const {
        return half_height_ - scale_ * elevation_bound(top - scene_.eye, sampling_.drop_factor, a, b);
    }

    // True unless the max levels show that no terrain between two samples (on the DEM) can rise
    // above the skyline: a crest located there could then fill nothing.
    bool crest_may_show(const Sample& previous, const Sample& next) const {
        if (!scene_.highest) return true;
        const int k = std::max(previous.level, next.level);
        // Level-0 positions of the samples, one node wider each side for the lattice's bend between them.
        const int p = previous.level, n = next.level;
        const double pc = (previous.col_at + sampling_.origin_col[p]) / sampling_.level_scale[p] + sampling_.level_offset[p];
        const double pr = (previous.row_at + sampling_.origin_row[p]) / sampling_.level_scale[p] + sampling_.level_offset[p];
        const double nc = (next.col_at + sampling_.origin_col[n]) / sampling_.level_scale[n] + sampling_.level_offset[n];
        const double nr = (next.row_at + sampling_.origin_row[n]) / sampling_.level_scale[n] + sampling_.level_offset[n];
        const double top = highest_in_box(std::min(pc, nc) - 1.0, std::max(pc, nc) + 1.0, std::min(pr, nr) - 1.0,
                                          std::max(pr, nr) + 1.0, k);
        return top > -infinity && !(highest_row(top, previous.distance, next.distance) > skyline_);
    }

    // Samples the terrain at `count` steps of the schedule: the knots placed
    // for the column and the steps' own constants make this the march's inner loop.
    // With Shades, a sample that can still fill a row (at or above half a row over the horizon when
    // it is read: the horizon only rises) reads its shade at once, from the cell of the same level
    // that it read its height in; the other samples read theirs when a fill needs it.
    template <bool Shades = true>
    void evaluate_block(const Step* steps, int count, Sample* out) {
        samples_ += count;
        // The loop's constants in locals: the stores into `out` could otherwise alias the members.
        const double eye = scene_.eye, half_height = half_height_, scale = scale_;
        const double fills_below = horizon_ - 0.5;
        const Pyramid* const shade = Shades ? scene_.shade : nullptr;
        const double* const bounds = bound_.data();
        const int last_segment = sampling_.segments - 1;
        for (int i = 0; i < count; ++i) {
            const Step& step = steps[i];
            Sample& s = out[i];
            const auto row_of = [&](double z) { return half_height - scale * (z - eye - step.drop) * step.inverse; };
            s.distance = step.distance;
            s.shade = -1.0;
            s.exit_row = bounds[std::min(step.knot, last_segment)];
            double c, r;
            position(step, c, r);
            const int k = step.level;
            s.level = k;
            const double col_at = (c - sampling_.level_offset[k]) * sampling_.level_scale[k] - sampling_.origin_col[k];
            const double row_at = (r - sampling_.level_offset[k]) * sampling_.level_scale[k] - sampling_.origin_row[k];
            s.col_at = col_at;
            s.row_at = row_at;
            const Grid& grid = dem_.level(k);
            double z;
            if (col_at >= 0.0 && row_at >= 0.0 && col_at < inner_col_[k] && row_at < inner_row_[k]) {
                // bilinear()'s interior test, with the level's bounds kept in doubles.
                const int j = static_cast<int>(col_at), i = static_cast<int>(row_at);
                const double a = col_at - j, b = row_at - i;
                const std::size_t node = static_cast<std::size_t>(i) * grid.cols + j;
                z = bilinear_cell(grid.data + node, grid.cols, a, b);
                if (!std::isnan(z)) {
                    const double row = row_of(z);
                    s.row = row;
                    s.valid = true;
                    if constexpr (Shades) {
                        if (shade && !(row > fills_below)) {
                            s.shade = shade_value(bilinear_cell(shade->level(k).data + node, grid.cols, a, b));
                        }
                    }
                    continue;
                }
                note_nodata(step);
            } else if (c >= -2.0 && r >= -2.0 && c <= last_col_ && r <= last_row_) {
                z = bilinear_edge(grid, col_at, row_at);
                if (!std::isnan(z)) {
                    s.row = row_of(z);
                    s.valid = true;
                    continue;
                }
                // NaN within the level's extent is nodata; beyond it (up to 2 cells out) there is no terrain.
                if (col_at >= -0.5 && row_at >= -0.5 && col_at <= grid.cols - 0.5 && row_at <= grid.rows - 0.5) {
                    note_nodata(step);
                }
            } else {
                s.exit_row = infinity;  // off the DEM, and so is all beyond it
            }
            s.row = infinity;
            s.valid = false;
        }
    }

    // A sample at `step` read nodata: what the nodata hides may be as high as the highest known height
    // of the DEM, anywhere from the step before (at most the level's longest step nearer) to this one.
    // gap_row_ keeps the highest image row (smallest row number) that such terrain could reach.
    void note_nodata(const Step& step) {
        if (std::isnan(scene_.nodata_top)) return;
        const double longest = options_.max_step_cells * options_.cell_size * std::ldexp(1.0, step.level);
        const double from = std::max(step.distance - longest, sampling_.first());
        gap_row_ = std::min(gap_row_, highest_row(scene_.nodata_top, std::min(from, step.distance), step.distance));
    }

    // Walks the column front to back. Samples that lie well below the
    // skyline, where nothing shows, only move the march on; the others fill
    // the image, and exposed crests and ends of the terrain are located
    // between samples.
    void march() {
        const double reach = options_.max_distance;
        first_ = 0;
        count_ = 0;
        cursor_ = -1.0;
        skip_blocks_ = 1;
        ensure(0);
        emit(at(0), at(0));
        if (at(0).distance >= reach) return;
        long n = 1;
        ensure(n);
        long last = 0;              // the sample before the current one: this schedule entry,
        bool last_between = false;  // or, when set, `between` (a crest or terrain end located between entries)
        Sample between;
        Sample none;
        const bool refine_peaks = options_.refine_peaks;
        while (true) {
            // Samples whose successor is held and that change nothing, in a loop of their own: the quiet
            // ones (below), and those at or below the skyline that are no crest to locate: emit could fill
            // no row for them, as the next row to fill, the one above the horizon, has its centre above the skyline.
            const double quiet_row = skyline_ + quiet_margin_;
            const double exit_at = exit_threshold();
            const Sample* const held = &at(first_ + count_ - 1);
            const Sample* sample = &at(n);
            for (; sample < held; ++sample) {
                const Sample& next = sample[1];
                const bool ends = refine_peaks && sample->valid && !next.valid;  // located in the loop below
                if (!(sample->row > quiet_row) || ends) {
                    if (ends || !(sample->row >= skyline_) ||
                        crest_candidate(last_between ? between : at(last), *sample, next)) {
                        break;
                    }
                }
                last = n++;
                last_between = false;
                if (next.exit_row >= exit_at) return;
            }
            const bool more = at(n).distance < reach;
            if (more) {
                const bool quiet = skips_ && at(n).row > skyline_ + quiet_margin_;
                const long after = n + 1 < first_ + count_ ? n + 1 : ensure(n + 1, quiet ? skyline_ + quiet_margin_ : infinity);
                if (after != n + 1) {
                    // Skipped a hidden block: its last entry is current, and stands in for the one before it,
                    // which lies in the block too, so that nothing is filled between them.
                    n = after;
                    between = at(n);
                    last_between = true;
                    continue;
                }
            }
            Sample& current = at(n);
            Sample& next = more ? at(n + 1) : none;
            const bool ends = refine_peaks && more && current.valid && !next.valid;
            if (current.row > skyline_ + quiet_margin_ && !ends) {
                // Hidden, and too far below the skyline to be a crest worth locating: emit would do nothing.
                last = n;
                last_between = false;
                if (!more || done(next)) break;
                ++n;
                continue;
            }
            Sample& previous = last_between ? between : at(last);
            bool stepped = false;
            if (crest_candidate(previous, current, next)) {
                Sample crest = refine(previous.distance, next.distance);
                if (crest.row < current.row) {
                    if (crest.distance < current.distance) {
                        emit(previous, crest);
                        emit(crest, current);
                    } else {
                        emit(previous, current);
                        emit(current, crest);
                        between = crest;
                        last_between = true;
                        stepped = true;
                    }
                } else {
                    emit(previous, current);
                }
            } else {
                emit(previous, current);
            }
            if (!stepped && ends) {
                // The terrain ends here (the DEM's edge, or nodata): find where, so that its silhouette does not
                // fall short by up to a step.
                Sample edge = last_valid(current, next.distance);
                emit(current, edge);
                between = edge;
                last_between = true;
                stepped = true;
            }
            if (!stepped) {
                last = n;
                last_between = false;
            }
            if (!more || done(next)) break;
            ++n;
        }
    }

    // True when `current` is a sampled crest (higher than both neighbours) above the skyline, or
    // close below it where the max levels allow the true crest between its neighbours to show
    // above it: the crest is then located. A crest that stays below the skyline fills nothing.
    bool crest_candidate(const Sample& previous, const Sample& current, const Sample& next) const {
        return current.row < skyline_ + refine_margin_rows && options_.refine_peaks && previous.valid && next.valid &&
               current.row < previous.row && current.row <= next.row &&
               (current.row < skyline_ || crest_may_show(previous, next));
    }

    // The farthest terrain before `invalid` (a distance with none), from `valid` on, by bisection.
    Sample last_valid(const Sample& valid, double invalid) {
        Sample found = valid;
        double lo = valid.distance, hi = invalid;
        for (int i = 0; i < golden_iterations; ++i) {
            const double mid = 0.5 * (lo + hi);
            Sample s = evaluate(mid);
            if (s.valid) {
                found = s;
                lo = mid;
            } else {
                hi = mid;
            }
        }
        return found;
    }

    // The terrain at any distance d (between the schedule's steps).
    Sample evaluate(double d) {
        const Step step = sampling_.step(d);
        Sample s;
        evaluate_block<false>(&step, 1, &s);
        return s;
    }

    // True once nothing beyond `next` can show in this column: the column is
    // full to the top of the image, the march has left the DEM, or no terrain
    // ahead, curved down, could rise above the skyline.
    bool done(const Sample& next) const { return next.exit_row >= exit_threshold(); }

    // done(next) is next.exit_row >= this: never without early exit; always once the column is full
    // (exit_row is -inf without skips, the segment's bound_ with them, and +inf off the DEM).
    double exit_threshold() const {
        if (!options_.early_exit) return NAN;
        return skyline_ <= 0.0 ? -infinity : skyline_;
    }

    // The highest point (smallest row) of the terrain between distances a and
    // b: the crest that a coarse step may straddle. Exactly (highest_between)
    // where the path between them crosses a few whole cells of known terrain;
    // elsewhere (the DEM's edge, nodata, a change of level) by golden-section search.
    Sample refine(double a, double b) {
        double highest = 0.0;
        if (highest_between(a, b, highest)) return evaluate(highest);
        double x1 = b - inverse_golden * (b - a);
        double x2 = a + inverse_golden * (b - a);
        Sample s1 = evaluate(x1);
        Sample s2 = evaluate(x2);
        for (int i = 0; i < golden_iterations; ++i) {
            if (s1.row < s2.row) {
                b = x2;
                x2 = x1;
                s2 = s1;
                x1 = b - inverse_golden * (b - a);
                s1 = evaluate(x1);
            } else {
                a = x1;
                x1 = x2;
                s1 = s2;
                x2 = a + inverse_golden * (b - a);
                s2 = evaluate(x2);
            }
        }
        return s1.row < s2.row ? s1 : s2;
    }

    // The brightness of a bilinear read of the hillshade: nodata reads as black.
    static double shade_value(double v) { return std::isnan(v) ? 0.0 : std::clamp(v, 0.0, 255.0); }

    double shade_of(Sample& s) const {
        if (s.shade < 0.0) {
            s.shade = shade_value(bilinear(scene_.shade->level(s.level), s.col_at, s.row_at));
        }
        return s.shade;
    }

    // Fills the rows that the segment from `near` to `far` newly covers: those
    // whose centre (row + 0.5) lies at or below the far end and above the
    // current horizon. Distance and shade are interpolated at the point of the
    // segment that the row's line of sight meets.
    void emit(Sample& near, Sample& far) {
        if (!far.valid) return;
        if (far.row < skyline_) {
            skyline_ = far.row;
            skyline_distance_ = far.distance;
            if (profile_distance_) {
                profile_distance_->push_back(far.distance);
                profile_tangent_->push_back((half_height_ - far.row) / scale_);
            }
        }
        // Row r is filled when r + 0.5 >= far.row; none above the horizon is unless far.row <= horizon - 0.5.
        if (far.row > horizon_ - 0.5) return;
        // The first row filled, max(0, ceil(far.row - 0.5)), without a call to ceil: far.row - 0.5 < H here.
        const double first = far.row - 0.5;
        int top = 0;
        if (first > 0.0) {
            top = static_cast<int>(first);
            if (top < first) ++top;
        }
        if (!near.valid && &near != &far) {
            flag_gap(top);
            return;
        }
        const bool want_shade = view_column_ != nullptr;
        const double far_shade = want_shade ? shade_of(far) : 0.0;
        const double near_shade = want_shade && near.valid ? shade_of(near) : far_shade;
        const double span = near.row - far.row;
        Ramp ramp;
        ramp.near_row = near.row - 0.5;
        ramp.per_row = near.valid && span > 0.0 ? 1.0 / span : 0.0;
        ramp.t_floor = ramp.per_row > 0.0 ? 0.0 : 1.0;
        ramp.near_distance = near.distance;
        ramp.distance_span = far.distance - near.distance;
        ramp.near_shade = near_shade;
        ramp.shade_span = far_shade - near_shade;
        const int end = horizon_;
        std::uint8_t* const view = view_column_;
        float* const distances = distance_column_;
        std::uint8_t* const classes = classes_column_;
        switch (planes_) {
            case 0: break;
            case 1: class_hint_ = fill<true, false, false>(ramp, top, end, view, distances, classes); break;
            case 2: fill<false, true, false>(ramp, top, end, view, distances, classes); break;
            case 3: class_hint_ = fill<true, true, false>(ramp, top, end, view, distances, classes); break;
            case 4: class_hint_ = fill<false, false, true>(ramp, top, end, view, distances, classes); break;
            case 5: class_hint_ = fill<true, false, true>(ramp, top, end, view, distances, classes); break;
            case 6: class_hint_ = fill<false, true, true>(ramp, top, end, view, distances, classes); break;
            default: class_hint_ = fill<true, true, true>(ramp, top, end, view, distances, classes); break;
        }
        if (mask_column_) std::fill(mask_column_ + top, mask_column_ + end, std::uint8_t{255});
        horizon_ = top;
    }

    // Writes rows [top, end) of a fill into the planes that the template flags
    // name and returns the distance class of its top row. Distance only falls
    // down the rows (t falls), so the class is constant over stretches of rows:
    // the top row's is found from the last fill's (the march moves away only
    // slowly), and each stretch ends where the distance, computed exactly as for
    // the distance plane, drops below the class's lower break, found by
    // bisection. The stretches are written bottom first, as write_ramp may
    // write a few rows above the rows it is given, and the stretch above then
    // writes them again.
    template <bool View, bool Distance, bool Classes>
    int fill(const Ramp& ramp, int top, int end, std::uint8_t* view, float* distances, std::uint8_t* classes) const {
        int d = class_hint_;
        if constexpr (!View && !Classes) {
            write_ramp<false, Distance, false>(ramp, top, end, d, view, distances, classes);
            return d;
        }
        const double* const breaks = options_.breaks.data();
        const double top_distance = ramp.distance(top);
        while (d < distance_classes - 1 && top_distance >= breaks[d]) ++d;
        while (d > 0 && top_distance < breaks[d - 1]) --d;
        const int top_class = d;
        if (end - top <= short_run_rows) {
            // A few rows (most fills far off): one pass over them, with nothing to set up.
            for (int r = top; r < end; ++r) {
                const double distance = ramp.distance(r);
                while (d > 0 && distance < breaks[d - 1]) --d;
                write_ramp<View, Distance, Classes>(ramp, r, r + 1, d, view, distances, classes);
            }
            return top_class;
        }
        // Stretch k: rows [starts[k], starts[k + 1]) of class classes_of[k].
        int starts[distance_classes + 1], classes_of[distance_classes];
        int stretches = 0;
        for (int r = top; r < end;) {
            int stop = end;
            if (d > 0 && ramp.distance(end - 1) < breaks[d - 1]) {
                int lo = r, hi = end - 1;  // distance(lo) >= the break > distance(hi)
                while (hi - lo > 1) {
                    const int mid = lo + (hi - lo) / 2;
                    (ramp.distance(mid) >= breaks[d - 1] ? lo : hi) = mid;
                }
                stop = hi;
            }
            starts[stretches] = r;
            classes_of[stretches++] = d;
            r = stop;
            if (r < end) {
                const double distance = ramp.distance(r);
                while (d > 0 && distance < breaks[d - 1]) --d;
            }
        }
        starts[stretches] = end;
        for (int k = stretches - 1; k >= 0; --k) {
            write_ramp<View, Distance, Classes>(ramp, starts[k], starts[k + 1], classes_of[k], view, distances, classes);
        }
        return top_class;
    }

    // Rows [top, horizon) come into view right behind nodata: unknown, so flagged as gaps.
    void flag_gap(int top) {
        fill_rows(tile_.view, top, horizon_, std::uint8_t{0});
        fill_rows(tile_.distance, top, horizon_, static_cast<float>(NAN));
        fill_rows(tile_.classes, top, horizon_, gap_class);
        fill_rows(tile_.mask, top, horizon_, std::uint8_t{0});
        horizon_ = top;
    }

    // Sets rows [first, end) of the current column of a tile plane, if that output is wanted.
    template <typename T>
    void fill_rows(std::vector<T>& plane, int first, int end, T value) const {
        if (plane.empty()) return;
        const std::size_t base = static_cast<std::size_t>(slot_) * camera_.image_height;
        T* const column = plane.data() + base;  // a pointer, not an iterator: std::fill of bytes is then a memset
        std::fill(column + first, column + end, value);
    }

    // Sky above the horizon: 16 grades by the elevation angle of the line of
    // sight, e = atan(y / sqrt(f^2 + x^2)) for film point (x, y), from the
    // horizontal (0) to the top of the image (15). Grade g starts at
    // e = g T / 16 (T the elevation of the image's top edge on the axis), so at
    // row H/2 - 0.5 - sqrt(f^2 + x^2) tan(g T / 16) / p.
    //
    // A column that crossed nodata first flags as gaps the rows still open whose line of sight
    // the nodata could block (those at or below gap_row_): only rows above it are known to be sky.
    void finish_column(int column) {
        if (gap_row_ < infinity) {
            const double first = gap_row_ - 0.5;
            int top = 0;
            if (first > 0.0) top = first < horizon_ ? static_cast<int>(std::ceil(first)) : horizon_;
            if (top < horizon_) flag_gap(top);
        }
        if (!tile_.view.empty()) {
            const double reach = sky_reach_;
            int end = horizon_;  // rows [start, end) take grade g
            for (int g = 0; g < distance_classes && end > 0; ++g) {
                int start = 0;
                if (g + 1 < distance_classes) {
                    const double row = half_height_ - 0.5 - reach * sky_tan_[g];
                    const double first = std::floor(row) + 1.0;  // +-inf or NaN for a degenerate camera
                    start = first > 0.0 ? (first < end ? static_cast<int>(first) : end) : 0;
                }
                fill_rows(tile_.view, start, end, static_cast<std::uint8_t>(g));
                end = start;
            }
        }
        fill_rows(tile_.distance, 0, horizon_, static_cast<float>(NAN));
        fill_rows(tile_.classes, 0, horizon_, std::uint8_t{0});
        fill_rows(tile_.mask, 0, horizon_, std::uint8_t{255});
        if (scene_.outputs->skyline) {
            scene_.outputs->skyline[column] = std::clamp(skyline_, 0.0, static_cast<double>(camera_.image_height));
        }
        if (scene_.outputs->skyline_distance) scene_.outputs->skyline_distance[column] = skyline_distance_;
        if (scene_.outputs->skyline_tangent) {
            scene_.outputs->skyline_tangent[column] =
                std::isnan(skyline_distance_) ? NAN : (half_height_ - skyline_) / scale_;
        }
    }

    // Copies the tile into the row-major outputs: a full tile of adjacent
    // columns in square blocks transposed in registers, the rest (a last,
    // narrower tile, or interleaved columns) an element at a time.
    // With `marks` (byte planes only), the mask of the plane's gap_class elements is written there too.
    template <typename T>
    void write_plane(const std::vector<T>& tile, T* out, std::uint8_t* marks = nullptr) const {
        if (tile.empty()) return;
        const int rows = camera_.image_height;
        const std::size_t width = camera_.image_width;
        const int n = static_cast<int>(tile_.columns.size());
        const bool adjacent = n == columns_per_task && tile_.columns.back() - tile_.columns.front() == n - 1;
        constexpr int block = sizeof(T) == 1 ? 16 : 4;
        static_assert(columns_per_task % block == 0, "a tile holds whole blocks");
        int r = 0;
        if (adjacent) {
            T* const corner = out + tile_.columns.front();
            // Floats stream past the caches (the outputs are not read again in the render) where the
            // tile's part of every row is whole cache lines: streaming part of a line costs more.
            const bool stream = sizeof(T) == 4 && reinterpret_cast<std::uintptr_t>(corner) % cache_line == 0 &&
                                width * sizeof(T) % cache_line == 0 && columns_per_task * sizeof(T) % cache_line == 0;
            for (; r + block <= rows; r += block) {
                if constexpr (sizeof(T) == 1) {
                    // The tile's piece of each row is part of a cache line, which the store must first read
                    // (the floats stream instead): ask for the next block's lines ahead, as the hardware
                    // prefetchers do not follow rows this far apart.
                    if (r + 2 * block <= rows) {
                        for (int q = 0; q < block; ++q) {
                            T* const ahead = corner + (r + block + q) * width;
                            __builtin_prefetch(ahead, 1);
                            if (marks) __builtin_prefetch(marks + (ahead - out), 1);
                        }
                    }
                }
                for (int k = 0; k < columns_per_task; k += block) {
                    const T* source = tile.data() + static_cast<std::size_t>(k) * rows + r;
                    T* target = corner + r * width + k;
                    if constexpr (sizeof(T) == 1) {
                        transpose_16x16(source, rows, target, width, marks ? marks + (target - out) : nullptr,
                                        gap_class);
                    } else {
                        transpose_4x4(source, rows, target, width, stream);
                    }
                }
            }
        }
        for (; r < rows; ++r) {
            T* line = out + r * width;
            for (int k = 0; k < n; ++k) line[tile_.columns[k]] = tile[static_cast<std::size_t>(k) * rows + r];
            if (marks) {
                std::uint8_t* mark_line = marks + r * width;
                for (int k = 0; k < n; ++k) mark_line[tile_.columns[k]] = line[tile_.columns[k]] == gap_class ? 0 : 255;
            }
        }
    }

    void write_out() const {
        write_plane(tile_.view, scene_.outputs->view);
        write_plane(tile_.distance, scene_.outputs->distance);
        const bool marks = !tile_.classes.empty() && tile_.mask.empty();
        write_plane(tile_.classes, scene_.outputs->classes, marks ? scene_.outputs->mask : nullptr);
        write_plane(tile_.mask, scene_.outputs->mask);
        store_fence();
    }

    const Scene& scene_;
    const Pyramid& dem_;
    const Camera& camera_;
    const Options& options_;
    const Sampling& sampling_;
    Tile tile_;
    double half_height_ = 0.0;
    double sky_tan_[distance_classes - 1] = {};  // sky_tan_[g] = tan((g + 1) T / 16), where sky grade g ends
    double last_col_ = 0.0;  // samples beyond these DEM coordinates (or before -2) are off the DEM
    double last_row_ = 0.0;
    double inner_col_[max_levels] = {};  // interior of each level: bilinear reads need no edge handling below these
    double inner_row_[max_levels] = {};
    double quiet_margin_ = 0.0;  // samples more than this many rows below the skyline need no emit
    bool skips_ = false;         // hidden stretches of a column are skipped (early exit, with max levels)
    std::vector<double> knot_col_;
    std::vector<double> knot_row_;
    std::vector<double> bound_;
    int group_columns_ = 1;            // columns that share an early-exit bound
    bool group_bounded_ = false;       // group_tangent_ holds the current column's group's bound
    std::vector<double> group_tangent_;  // per segment: tangent of the highest elevation the group can show from there on
    std::vector<double> outer_col_[2];   // knots of the group's outer columns
    std::vector<double> outer_row_[2];
    std::vector<Sample> block_;     // evaluated schedule entries first_ .. first_ + count_ - 1
    std::vector<Step> own_steps_;   // the block's steps, when the schedule has no table
    long first_ = 0;
    int count_ = 0;
    int skip_blocks_ = 1;           // blocks the next hidden test tries to skip at once
    double cursor_ = -1.0;          // distance of the last step generated without a table; < 0 before the first
    int slot_ = 0;
    int planes_ = 0;                // the tile planes a fill writes: 1 view, 2 distance, 4 classes
    std::uint8_t* view_column_ = nullptr;      // the current column of each tile plane, or null
    float* distance_column_ = nullptr;
    std::uint8_t* classes_column_ = nullptr;
    std::uint8_t* mask_column_ = nullptr;
    int class_hint_ = 0;      // distance class of the top row of the last fill
    double sin_az_ = 0.0;
    double cos_az_ = 1.0;
    double scale_ = 1.0;
    double sky_reach_ = 1.0;          // the column's film distance from the eye, pixels (Camera::column_reach)
    int horizon_ = 0;
    double skyline_ = infinity;
    double skyline_distance_ = NAN;   // map distance of the terrain at the skyline; NaN while none shows
    std::vector<double>* profile_distance_ = nullptr;  // the column's rising skyline, when asked for
    std::vector<double>* profile_tangent_ = nullptr;
    double gap_row_ = infinity;  // highest row that terrain hidden by nodata the column crossed could reach
    double samples_ = 0.0;
};

void require(bool condition, const std::string& message) {
    if (!condition) throw InvalidArgument(message);
}

void validate(const Grid& dem, const Grid& shade, const FrameMap& map, const Camera& camera,
              const Options& options, const Outputs& outputs) {
    require(dem.data != nullptr && dem.rows >= 1 && dem.cols >= 1, "dem: the DEM must have at least one cell");
    if (outputs.view) {
        require(shade.data != nullptr && shade.rows == dem.rows && shade.cols == dem.cols,
                "shade: the hillshade must have the DEM's shape");
    }
    require(map.col != nullptr && map.row != nullptr && map.nx >= 2 && map.ny >= 2 && map.step > 0.0 &&
                std::isfinite(map.step) && std::isfinite(1.0 / map.step),
            "frame map: needs at least 2 x 2 lattice points and a positive step");
    require(camera.focal_length_mm > 0.0 && std::isfinite(camera.focal_length_mm),
            "focal_length: must be a positive number of millimetres");
    require(camera.film_width_mm > 0.0 && std::isfinite(camera.film_width_mm),
            "film_width: must be a positive number of millimetres");
    require(camera.image_width >= 1 && camera.image_height >= 1, "image_width: the image needs at least one pixel");
    require(camera.projection == Projection::Planar ||
                camera.film_width_mm / camera.focal_length_mm <= 2.0 * 3.14159265358979323846 * (1.0 + 1e-12),
            "horizontal_fov: a cylindrical film spans at most 360 degrees (film_width <= 2 pi focal_length)");
    require(std::isfinite(camera.azimuth), "azimuth: must be a finite angle");
    require(options.max_distance > 0.0 && std::isfinite(options.max_distance),
            "max_distance: must be a positive number of metres");
    require(options.max_distance / map.step < 1e7, "max_distance: too many lattice steps; use a coarser frame map");
    require(std::isfinite(options.observer_height), "observer_height: must be a finite number of metres");
    require(std::isfinite(options.refraction), "refraction: must be a finite coefficient");
    require(options.earth_radius > 0.0, "earth_radius: must be positive");
    require(options.min_step > 0.0, "min_step: must be a positive number of metres");
    require(options.growth_pixels > 0.0, "growth_pixels: must be positive");
    require(options.min_growth >= 0.0 && std::isfinite(options.min_growth), "min_growth: must not be negative");
    require(options.max_step_cells > 0.0, "max_step_cells: must be positive");
    require(options.cell_size > 0.0 && std::isfinite(options.cell_size), "cell_size: must be positive");
    require(options.lod_pixels > 0.0, "lod_pixels: must be positive");
    // Bounds on the samples along a column, so that every render ends: the
    // growth of the steps (a fraction of the distance) and the longest step.
    const double pixel_angle = camera.pixel_mm() / camera.focal_length_mm;
    require(pixel_angle >= 1e-9,
            "film_width: a pixel (film_width / image_width) must subtend 1e-9 rad or more at the focal length");
    require(std::max(options.growth_pixels * pixel_angle, options.min_growth) >= 1e-9,
            "growth_pixels: the step growth (growth_pixels pixel angles, or min_growth) must be 1e-9 or more");
    require(options.max_distance / (options.max_step_cells * options.cell_size) <= 1e8,
            "max_step_cells: the longest step (max_step_cells * cell_size) must be at least max_distance / 1e8");
    require(options.min_step >= 1e-6, "min_step: must be at least a micrometre");
    // The exponential march's samples a column: 1/g of min_step up to min_step / g, then
    // ln(D g / min_step) / g growing ones, then at most D / longest capped ones.
    const double growth = std::max(options.growth_pixels * pixel_angle, options.min_growth);
    const double longest = options.max_step_cells * options.cell_size;
    const double shortest = std::min(options.min_step, longest);
    const double per_column = 1.0 / growth + std::log(std::max(1.0, options.max_distance * growth / shortest)) / growth +
                              options.max_distance / longest;
    require(options.schedule == Schedule::Uniform || per_column <= 1e8,
            "growth_pixels: the sampling would take over 1e8 samples a column; raise growth_pixels or min_step");
    require(options.threads >= 0, "threads: must be 0 (all cores) or more");
    for (std::size_t i = 1; i < options.breaks.size(); ++i) {
        require(options.breaks[i] > options.breaks[i - 1], "distance_breaks: must increase strictly");
    }
}

// Writes a zero into every 4 KiB of elements [begin, end) of `plane` (if any), so that the system
// maps and zeroes its pages there; the renderers write every element afterwards.
template <typename T>
void touch_pages(T* plane, std::size_t begin, std::size_t end) {
    if (plane == nullptr || begin >= end) return;
    constexpr std::size_t stride = 4096 / sizeof(T);
    for (std::size_t i = begin; i < end; i += stride) plane[i] = T{};
    plane[end - 1] = T{};
}

// The columns of task `task` out of `tasks`.
std::vector<int> task_columns(int task, int tasks, int width, ColumnOrder order) {
    std::vector<int> columns;
    if (order == ColumnOrder::Adjacent) {
        for (int c = task * columns_per_task; c < std::min(width, (task + 1) * columns_per_task); ++c) {
            columns.push_back(c);
        }
    } else {
        for (int c = task; c < width; c += tasks) columns.push_back(c);
    }
    return columns;
}

}  // namespace

namespace {

// The DEM height under the observer, from level 0, whose grid starts at node (row0, col0) of a
// frame of frame_cols x frame_rows level-0 nodes.
double observer_ground(const Grid& dem, const FrameMap& map, int col0, int row0, int frame_cols, int frame_rows) {
    double col = 0.0, row = 0.0;
    require(map.locate(0.0, 0.0, col, row), "observer: the observer is not on the frame map");
    // An observer on the DEM's outer edge may land a rounding error outside it: it stands on the edge.
    const double tolerance = 1e-6;
    if (col < -0.5 && col >= -0.5 - tolerance) col = -0.5;
    if (row < -0.5 && row >= -0.5 - tolerance) row = -0.5;
    if (col > frame_cols - 0.5 && col <= frame_cols - 0.5 + tolerance) col = frame_cols - 0.5;
    if (row > frame_rows - 0.5 && row <= frame_rows - 0.5 + tolerance) row = frame_rows - 0.5;
    col -= col0;
    row -= row0;
    const double ground = bilinear(dem, col, row);
    if (std::isnan(ground) && col >= -0.5 && row >= -0.5 && col <= dem.cols - 0.5 && row <= dem.rows - 0.5) {
        // The bilinear height needs the four nodes around the observer: say so when its own cell has one.
        const int j = std::clamp(static_cast<int>(std::lround(col)), 0, dem.cols - 1);
        const int i = std::clamp(static_cast<int>(std::lround(row)), 0, dem.rows - 1);
        require(std::isnan(dem.at(i, j)),
                "observer: the observer is too close to nodata: the height under it is interpolated from the four "
                "nearest cell centres, and one of them has no data; move the observer a cell away from the gap, "
                "or fill the DEM's gaps (gdal_fillnodata.py)");
    }
    require(!std::isnan(ground), "observer: the DEM has no data under the observer; move the observer onto a "
                                 "cell with a height, or fill the DEM's gaps (gdal_fillnodata.py)");
    return ground;
}

// Renders the scene set up by render or render_levels (eye, levels and frame set).
// The highest known height of the grids scanned, and whether any of them holds nodata.
struct HeightScan {
    float top = -std::numeric_limits<float>::infinity();
    bool nodata = false;

    void add(const Grid& grid) {
        const std::size_t cells = static_cast<std::size_t>(grid.rows) * grid.cols;
        for (std::size_t k = 0; k < cells; ++k) {
            const float z = grid.data[k];
            if (std::isfinite(z)) {
                top = std::max(top, z);
            } else {
                nodata = true;
            }
        }
    }
};

// The grid the max levels are built from: `grid` itself, or with nodata a copy in `storage`
// where each nodata node is the highest known height, so that the shortcuts (skips, early
// exit, crest tests) never pass over nodata that could hide a view.
Grid max_level_base(const Grid& grid, const HeightScan& scan, std::vector<float>& storage) {
    if (!scan.nodata) return grid;
    storage.assign(grid.data, grid.data + static_cast<std::size_t>(grid.rows) * grid.cols);
    for (float& z : storage) {
        if (!std::isfinite(z)) z = scan.top;
    }
    Grid base = grid;
    base.data = storage.data();
    return base;
}

// What render and render_levels set alike in the scene: the geometry, the outputs, the eye
// and the nodata height; the caller adds the levels and the sampling.
Scene common_scene(const FrameMap& map, const Camera& camera, const Options& options, const Outputs& outputs,
                   double ground, const HeightScan& scan, int frame_cols, int frame_rows) {
    Scene scene;
    scene.map = &map;
    scene.camera = &camera;
    scene.options = &options;
    scene.outputs = &outputs;
    scene.eye = ground + options.observer_height;
    scene.nodata_top = scan.nodata ? static_cast<double>(scan.top) : NAN;
    scene.frame_cols = frame_cols;
    scene.frame_rows = frame_rows;
    return scene;
}

Summary render_scene(const Scene& scene, double ground, const Camera& camera, const Options& options,
                     const Outputs& outputs, Progress& progress) {
    if (outputs.profile) {
        outputs.profile->distance.assign(camera.image_width, {});
        outputs.profile->tangent.assign(camera.image_width, {});
    }
    Summary summary;
    summary.ground_height = ground;
    summary.levels = scene.dem->levels();
    const int columns = camera.image_width;
    const int tasks = (columns + columns_per_task - 1) / columns_per_task;
    int threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
    threads = std::clamp(threads, 1, tasks);

    std::atomic<int> next_task{0};
    std::atomic<int> columns_done{0};
    std::atomic<bool> stop{false};
    std::mutex mutex;
    std::condition_variable finished;
    int workers_finished = 0;
    double samples = 0.0;
    std::exception_ptr failure;

    // Every worker first touches the pages of a band of rows of each output,
    // and waits for the others: the system zeroes an output's fresh pages when
    // they are first written, which goes faster in long runs on all threads at
    // once than in the short row pieces of the tiles.
    std::atomic<int> bands_done{0};
    const std::size_t pixels = static_cast<std::size_t>(camera.image_width) * camera.image_height;
    const auto touch = [&](int band) {
        const std::size_t begin = pixels * band / threads, end = pixels * (band + 1) / threads;
        touch_pages(outputs.view, begin, end);
        touch_pages(outputs.distance, begin, end);
        touch_pages(outputs.classes, begin, end);
        touch_pages(outputs.mask, begin, end);
        bands_done.fetch_add(1);
        while (bands_done.load() < threads) std::this_thread::yield();
    };

    // Progress is the share of columns rendered, counted column by column by every worker and
    // reported from the calling thread at each hundredth of the columns, and every 50 ms in
    // between (a render of 50 ms reports as evenly as a long one); a false answer (or an
    // exception) stops every worker between columns.
    bool cancelled = false;
    std::exception_ptr report_failure;
    auto last_report = std::chrono::steady_clock::now();
    long long last_hundredth = 0;
    const auto report = [&](bool now) {
        if (cancelled) return;
        const int done = columns_done.load(std::memory_order_relaxed);
        const long long hundredth = 100LL * done / columns;
        const auto time = std::chrono::steady_clock::now();
        if (!now && hundredth == last_hundredth && time - last_report < std::chrono::milliseconds(50)) return;
        last_report = time;
        last_hundredth = hundredth;
        bool go_on = true;
        try {
            go_on = progress.report(static_cast<double>(done) / columns);
        } catch (...) {
            report_failure = std::current_exception();
            go_on = false;
        }
        if (!go_on) {
            cancelled = true;
            stop = true;
        }
    };

    // Worker `band` 0 is the calling thread, whose caches already hold the inputs; it reports progress
    // between its columns (through the bindings, which take Python's lock for it: a slow callback
    // slows this worker, never the others).
    const std::function<void()> count_and_report = [&] {
        columns_done.fetch_add(1, std::memory_order_relaxed);
        report(false);
    };
    const std::function<void()> count = [&] { columns_done.fetch_add(1, std::memory_order_relaxed); };
    auto work = [&](int band) {
        touch(band);
        try {
            ColumnRenderer renderer(scene);
            while (!stop.load(std::memory_order_relaxed)) {
                // Claims of an eighth of a worker's share of the tasks left (at most tasks_per_claim): every
                // worker gets several even on narrow images, and they shrink towards the end, so that the
                // workers finish together.
                const int left = tasks - next_task.load(std::memory_order_relaxed);
                const int size = std::clamp(left / (8 * threads), 1, tasks_per_claim);
                const int claim = next_task.fetch_add(size);
                if (claim >= tasks) break;
                for (int task = claim; task < std::min(tasks, claim + size); ++task) {
                    if (stop.load(std::memory_order_relaxed)) break;
                    const std::vector<int> mine = task_columns(task, tasks, columns, options.column_order);
                    renderer.run(mine, stop, band == 0 ? count_and_report : count);
                }
            }
            std::lock_guard<std::mutex> lock(mutex);
            samples += renderer.samples();
        } catch (...) {
            std::lock_guard<std::mutex> lock(mutex);
            if (!failure) failure = std::current_exception();
            stop = true;
        }
        std::lock_guard<std::mutex> lock(mutex);
        ++workers_finished;
        finished.notify_all();
    };

    std::vector<std::thread> pool;
    pool.reserve(threads - 1);
    for (int i = 1; i < threads; ++i) pool.emplace_back(work, i);
    work(0);
    {
        std::unique_lock<std::mutex> lock(mutex);
        while (workers_finished < threads) {
            finished.wait_for(lock, std::chrono::milliseconds(5), [&] { return workers_finished == threads; });
            if (workers_finished == threads) break;
            lock.unlock();
            report(false);
            lock.lock();
        }
    }
    for (auto& thread : pool) thread.join();
    if (report_failure) std::rethrow_exception(report_failure);
    if (failure) std::rethrow_exception(failure);
    if (cancelled) throw Cancelled();
    if (!progress.report(1.0)) throw Cancelled();
    summary.samples = samples;
    return summary;
}

}  // namespace

Summary render(const Grid& dem, const Grid& shade, const FrameMap& map, const Camera& camera,
               const Options& options, const Outputs& outputs, Progress& progress) {
    validate(dem, shade, map, camera, options, outputs);
    const double ground = observer_ground(dem, map, 0, 0, dem.cols, dem.rows);

    const Pyramid dem_levels(dem, Reduce::Mean, levels_within_reach(options, camera));
    Pyramid shade_levels;
    if (outputs.view) shade_levels = Pyramid(shade, Reduce::Mean, dem_levels.levels());
    HeightScan scan;
    scan.add(dem);
    std::vector<float> filled;
    Pyramid highest;
    if (options.early_exit || options.refine_peaks) {
        highest = Pyramid(max_level_base(dem, scan, filled), Reduce::Max, max_levels);
    }

    const Sampling sampling(options, camera, map, dem_levels.levels());
    Scene scene = common_scene(map, camera, options, outputs, ground, scan, dem.cols, dem.rows);
    scene.sampling = &sampling;
    scene.dem = &dem_levels;
    scene.shade = outputs.view ? &shade_levels : nullptr;
    scene.highest = options.early_exit || options.refine_peaks ? &highest : nullptr;
    return render_scene(scene, ground, camera, options, outputs, progress);
}


Summary render_levels(const Pyramid& dem, const Pyramid* shade, int frame_cols, int frame_rows, const FrameMap& map,
                      const Camera& camera, const Options& options, const Outputs& outputs, Progress& progress) {
    require(dem.levels() >= 1, "dem: needs at least one level");
    validate(dem.level(0), shade ? shade->level(0) : Grid{}, map, camera, options, outputs);
    require(dem.levels() <= max_levels, "dem: too many levels of detail");
    require(frame_cols >= 1 && frame_rows >= 1, "dem: the frame needs at least one cell");
    for (int k = 0; k < dem.levels(); ++k) {
        const Grid& grid = dem.level(k);
        require(grid.data != nullptr && grid.rows >= 1 && grid.cols >= 1, "dem: every level needs at least one cell");
        if (outputs.view) {
            require(shade && shade->levels() == dem.levels() && shade->level(k).rows == grid.rows &&
                        shade->level(k).cols == grid.cols,
                    "shade: every level of the hillshade must have the shape of the DEM's");
        }
    }
    const double ground = observer_ground(dem.level(0), map, dem.origin_col(0), dem.origin_row(0), frame_cols, frame_rows);
    // The levels are read, not built: exact max levels exist only for level 0, built from it, so the
    // shortcuts that need an upper bound of the terrain (skips of hidden stretches, early exit, the
    // crest tests) work on level 0's reads only; beyond, every bound is +inf (nothing is skipped, no
    // column stops early, every sampled crest near the skyline is located). With nodata, the highest
    // known height is taken over all levels, and stands in for nodata in the max levels.
    HeightScan scan;
    for (int k = 0; k < dem.levels(); ++k) scan.add(dem.level(k));
    Sampling sampling(options, camera, map, dem.levels());
    for (int k = 0; k < dem.levels(); ++k) {
        sampling.origin_col[k] = dem.origin_col(k);
        sampling.origin_row[k] = dem.origin_row(k);
    }
    std::vector<float> filled;
    Pyramid highest;
    if (options.early_exit || options.refine_peaks) {
        highest = Pyramid(max_level_base(dem.level(0), scan, filled), Reduce::Max, max_levels);
    }
    Scene scene = common_scene(map, camera, options, outputs, ground, scan, frame_cols, frame_rows);
    scene.sampling = &sampling;
    scene.dem = &dem;
    scene.shade = outputs.view ? shade : nullptr;
    scene.highest = options.early_exit || options.refine_peaks ? &highest : nullptr;
    scene.highest_level0_only = true;
    scene.highest_col0 = dem.origin_col(0);
    scene.highest_row0 = dem.origin_row(0);
    return render_scene(scene, ground, camera, options, outputs, progress);
}

int levels_of_detail(const Options& options, const Camera& camera) { return levels_within_reach(options, camera); }

void hillshade(const Grid& dem, float* out, const HillshadeOptions& options) {
    require(dem.data != nullptr && dem.rows >= 1 && dem.cols >= 1 && out != nullptr,
            "dem: the DEM must have at least one cell");
    const double det = options.dx_dcol * options.dy_drow - options.dx_drow * options.dy_dcol;
    require(std::isfinite(det) && det != 0.0, "hillshade: the grid's cell vectors must not be parallel");
    // (dz/dcol, dz/drow) = J^T (dz/dx, dz/dy), so (dz/dx, dz/dy) = J^-T (dz/dcol, dz/drow).
    const double a = options.dy_drow / det, b = -options.dy_dcol / det;
    const double c = -options.dx_drow / det, d = options.dx_dcol / det;
    const double lx = std::sin(options.light_azimuth) * std::cos(options.light_altitude);
    const double ly = std::cos(options.light_azimuth) * std::cos(options.light_altitude);
    const double lz = std::sin(options.light_altitude);
    const int rows = dem.rows, cols = dem.cols;
    for (int i = 0; i < rows; ++i) {
        for (int j = 0; j < cols; ++j) {
            const float centre = dem.at(i, j);
            float* target = out + static_cast<std::size_t>(i) * cols + j;
            if (std::isnan(centre)) {
                *target = NAN;
                continue;
            }
            auto z = [&](int di, int dj) {
                const int ii = std::clamp(i + di, 0, rows - 1);
                const int jj = std::clamp(j + dj, 0, cols - 1);
                const float v = dem.at(ii, jj);
                return std::isnan(v) ? static_cast<double>(centre) : static_cast<double>(v);
            };
            // Horn's weights over the 3 x 3 neighbourhood, per unit of node spacing.
            const double dz_dcol = ((z(-1, 1) + 2 * z(0, 1) + z(1, 1)) - (z(-1, -1) + 2 * z(0, -1) + z(1, -1))) / 8.0;
            const double dz_drow = ((z(1, -1) + 2 * z(1, 0) + z(1, 1)) - (z(-1, -1) + 2 * z(-1, 0) + z(-1, 1))) / 8.0;
            const double zx = a * dz_dcol + b * dz_drow;
            const double zy = c * dz_dcol + d * dz_drow;
            const double lambert = (-zx * lx - zy * ly + lz) / std::sqrt(zx * zx + zy * zy + 1.0);
            *target = static_cast<float>(255.0 * std::max(0.0, lambert));
        }
    }
}

}  // namespace perspective
