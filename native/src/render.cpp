// Ray marching along each image column and the front-to-back fill.
//
// Each image column is one azimuth (the shot is horizontal). Along it the DEM
// is read at growing distances; each sample projects by the collinearity
// equations to a continuous image row, and the rows between the current
// horizon of the column and the new sample are filled front to back, with the
// distance and shade interpolated along the segment between consecutive
// samples, so that no row is left empty between them.
#include "perspective/render.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <exception>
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
constexpr int columns_per_task = 16;                   // columns a worker renders before writing them out
constexpr int max_levels = 12;                         // levels of detail at most (2^11 cells a node)
constexpr int bound_level = 3;                         // early exit bounds heights over blocks of 2^3 cells at least

// One terrain sample along a column.
struct Sample {
    double distance = 0.0;  // map distance from the observer, metres
    double row = infinity;  // continuous image row it projects to; +inf when there is no terrain
    double col_at = 0.0;    // where it lies on the grid of its level of detail
    double row_at = 0.0;
    int level = 0;          // level of detail it was read from
    double shade = -1.0;    // brightness, read on first use; -1 until then
    bool valid = false;     // terrain was found there
    bool outside = false;   // it lies off the DEM, and so does all beyond it
};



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
    const Pyramid* highest = nullptr; // max levels of the DEM, or null without early exit
    const FrameMap* map = nullptr;
    const Camera* camera = nullptr;
    const Options* options = nullptr;
    const Outputs* outputs = nullptr;
    double eye = 0.0;                 // eye height, metres
};

class ColumnRenderer {
public:
    explicit ColumnRenderer(const Scene& scene)
        : scene_(scene), dem_(*scene.dem), camera_(*scene.camera), options_(*scene.options) {
        drop_factor_ = options_.curvature ? (1.0 - options_.refraction) / (2.0 * options_.earth_radius) : 0.0;
        const double pixel_angle = camera_.pixel_mm() / camera_.focal_length_mm;
        growth_ = std::max(options_.growth_pixels * pixel_angle, options_.min_growth);
        half_height_ = 0.5 * camera_.image_height;
        top_angle_ = std::atan(half_height_ * camera_.pixel_mm() / camera_.focal_length_mm);
        const int levels = dem_.levels();
        for (int k = 0; k < levels; ++k) {
            const double size = std::ldexp(1.0, k);
            level_scale_[k] = 1.0 / size;
            level_offset_[k] = 0.5 * (size - 1.0);
            level_max_step_[k] = options_.max_step_cells * options_.cell_size * size;
            // Level k serves once its cell is no wider than lod_pixels footprints of a pixel, d * pixel_angle.
            level_from_[k] = k == 0 ? 0.0 : options_.cell_size * size / (options_.lod_pixels * pixel_angle);
        }
        level_count_ = levels;
        last_col_ = dem_.level(0).cols + 1.0;
        last_row_ = dem_.level(0).rows + 1.0;
        min_step_ = std::min(options_.min_step, level_max_step_[0]);
        knot_step_ = scene.map->step;
        inverse_knot_step_ = 1.0 / knot_step_;
        segments_ = std::max(1, static_cast<int>(std::ceil(options_.max_distance / knot_step_)));
        knots_ = segments_ + 2;
        knot_col_.resize(knots_);
        knot_row_.resize(knots_);
        bound_.resize(segments_);
        const int rows = camera_.image_height;
        if (scene.outputs->view) tile_.view.resize(static_cast<std::size_t>(columns_per_task) * rows);
        if (scene.outputs->distance) tile_.distance.resize(static_cast<std::size_t>(columns_per_task) * rows);
        if (scene.outputs->classes) tile_.classes.resize(static_cast<std::size_t>(columns_per_task) * rows);
        if (scene.outputs->mask) tile_.mask.resize(static_cast<std::size_t>(columns_per_task) * rows);
    }

    // Renders `columns` into the tile, then writes the tile into the outputs.
    // Stops between columns once `stop` is set, leaving the outputs unwritten.
    void run(const std::vector<int>& columns, const std::atomic<bool>& stop) {
        tile_.columns = columns;
        for (std::size_t k = 0; k < columns.size(); ++k) {
            if (stop.load(std::memory_order_relaxed)) return;
            render_column(columns[k], static_cast<int>(k));
        }
        write_out();
    }

    double samples() const { return samples_; }

private:
    void render_column(int column, int slot) {
        slot_ = slot;
        const double theta = camera_.column_angle(column);
        const double azimuth = camera_.azimuth + theta;
        sin_az_ = std::sin(azimuth);
        cos_az_ = std::cos(azimuth);
        scale_ = camera_.focal_length_mm / (camera_.pixel_mm() * std::cos(theta));
        film_x_ = camera_.column_film_x(column);
        horizon_ = camera_.image_height;
        skyline_ = infinity;
        level_ = 0;
        class_hint_ = 0;
        level_until_ = level_count_ > 1 ? level_from_[1] : infinity;
        place_knots();
        if (options_.early_exit && scene_.highest) bound_heights();
        march();
        finish_column(column);
    }

    // DEM positions at every lattice step along the column's azimuth; between
    // them the position is linear in distance (the lattice is bilinear, so
    // this errs by less than the lattice itself: under a millimetre).
    void place_knots() {
        for (int m = 0; m < knots_; ++m) {
            const double d = m * knot_step_;
            double c, r;
            if (scene_.map->locate(d * sin_az_, d * cos_az_, c, r)) {
                knot_col_[m] = c;
                knot_row_[m] = r;
            } else {
                knot_col_[m] = knot_row_[m] = NAN;
            }
        }
    }

    // The lattice segment [m, m + 1) knot steps that holds distance d; the
    // reach itself belongs to the last segment.
    int segment_of(double d) const {
        const double g = d * inverse_knot_step_;
        return g < segments_ - 1 ? static_cast<int>(g) : segments_ - 1;
    }

    // bound_[m]: the highest tan(elevation) that any terrain between the start
    // of segment m and the reach could show at, from the max levels of the
    // DEM over the blocks the column crosses, widened by one block each side.
    void bound_heights() {
        const Pyramid& highest = *scene_.highest;
        double suffix = -infinity;
        for (int m = segments_ - 1; m >= 0; --m) {
            const double a = m * knot_step_;
            const double b = std::min((m + 1) * knot_step_, options_.max_distance);
            double top = -infinity;
            const double c0 = knot_col_[m], c1 = knot_col_[m + 1], r0 = knot_row_[m], r1 = knot_row_[m + 1];
            if (std::isfinite(c0) && std::isfinite(c1)) {
                const int k = std::min(highest.levels() - 1, std::max(bound_level, level_at(b)));
                const Grid& grid = highest.level(k);
                // Clamped before the cast: a knot may lie anywhere the frame map says, far off the DEM.
                const auto node = [](double v) { return static_cast<int>(std::floor(std::clamp(v, -1e9, 1e9))); };
                const int j0 = std::max(0, (node(std::min(c0, c1)) >> k) - 1);
                const int j1 = std::min(grid.cols - 1, ((node(std::max(c0, c1)) + 1) >> k) + 1);
                const int i0 = std::max(0, (node(std::min(r0, r1)) >> k) - 1);
                const int i1 = std::min(grid.rows - 1, ((node(std::max(r0, r1)) + 1) >> k) + 1);
                for (int i = i0; i <= i1; ++i) {
                    for (int j = j0; j <= j1; ++j) top = std::max(top, static_cast<double>(grid.at(i, j)));
                }
            }
            if (top > -infinity) suffix = std::max(suffix, elevation_bound(top - scene_.eye, drop_factor_, std::max(a, min_step_), b));
            bound_[m] = suffix;
        }
    }

    int level_at(double d) const {
        int k = 0;
        while (k + 1 < level_count_ && d >= level_from_[k + 1]) ++k;
        return k;
    }

    // level_at for distances that only grow, as along the march: amortised O(1).
    int level_along(double d) {
        while (d >= level_until_) {
            ++level_;
            level_until_ = level_ + 1 < level_count_ ? level_from_[level_ + 1] : infinity;
        }
        return level_;
    }

    void march() {
        const double reach = options_.max_distance;
        Sample last = evaluate(std::min(min_step_, reach));
        emit(last, last);
        if (last.distance >= reach) return;
        Sample current = evaluate(next_distance(last.distance));
        while (true) {
            const bool more = current.distance < reach;
            Sample next = more ? evaluate(next_distance(current.distance)) : Sample{};
            bool stepped = false;
            // The first test is rarely true (most samples lie below the skyline), so it goes first.
            if (current.row < skyline_ + refine_margin_rows && options_.refine_peaks && last.valid && next.valid &&
                current.row < last.row && current.row <= next.row) {
                Sample crest = refine(last.distance, next.distance);
                if (crest.row < current.row) {
                    if (crest.distance < current.distance) {
                        emit(last, crest);
                        emit(crest, current);
                    } else {
                        emit(last, current);
                        emit(current, crest);
                        last = crest;
                        stepped = true;
                    }
                } else {
                    emit(last, current);
                }
            } else {
                emit(last, current);
            }
            if (!stepped && options_.refine_peaks && more && current.valid && !next.valid) {
                // The terrain ends here (the DEM's edge, or nodata): find where, so that its silhouette does not
                // fall short by up to a step.
                Sample edge = last_valid(current, next.distance);
                emit(current, edge);
                last = edge;
                stepped = true;
            }
            if (!stepped) last = current;
            if (!more || done(next)) break;
            current = next;
        }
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

    double next_distance(double d) {
        const double longest = level_max_step_[level_along(d)];
        double step = longest;
        if (options_.schedule == Schedule::Exponential) step = std::clamp(growth_ * d, min_step_, longest);
        return std::min(d + step, options_.max_distance);
    }

    Sample evaluate(double d) {
        ++samples_;
        Sample s;
        s.distance = d;
        const double g = d * inverse_knot_step_;
        const int m = g < knots_ - 2 ? static_cast<int>(g) : knots_ - 2;  // compared before the cast: g may be huge
        const double f = g - m;
        const double c = knot_col_[m] + f * (knot_col_[m + 1] - knot_col_[m]);
        const double r = knot_row_[m] + f * (knot_row_[m + 1] - knot_row_[m]);
        s.outside = !(c >= -2.0 && r >= -2.0 && c <= last_col_ && r <= last_row_);
        if (s.outside) return s;
        const int k = d >= level_from_[level_] ? level_along(d) : level_at(d);
        s.level = k;
        s.col_at = (c - level_offset_[k]) * level_scale_[k];
        s.row_at = (r - level_offset_[k]) * level_scale_[k];
        const double z = bilinear(dem_.level(k), s.col_at, s.row_at);
        if (std::isnan(z)) return s;
        const double rise = z - scene_.eye - drop_factor_ * d * d;
        s.row = half_height_ - scale_ * rise / d;
        s.valid = true;
        return s;
    }

    // True once nothing beyond `next` can show in this column: the column is
    // full to the top of the image, the march has left the DEM, or no terrain
    // ahead, curved down, could rise above the skyline.
    bool done(const Sample& next) const {
        if (!options_.early_exit) return false;
        if (skyline_ <= 0.0 || next.outside) return true;
        if (!scene_.highest) return false;
        return half_height_ - scale_ * bound_[segment_of(next.distance)] >= skyline_;
    }

    // The highest point (smallest row) of the terrain between distances a and
    // b, by golden-section search: the crest that a coarse step may straddle.
    Sample refine(double a, double b) {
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

    double shade_of(Sample& s) const {
        if (s.shade < 0.0) {
            const double v = bilinear(scene_.shade->level(s.level), s.col_at, s.row_at);
            s.shade = std::isnan(v) ? 0.0 : std::clamp(v, 0.0, 255.0);
        }
        return s.shade;
    }

    // Fills the rows that the segment from `near` to `far` newly covers: those
    // whose centre (row + 0.5) lies at or below the far end and above the
    // current horizon. Distance and shade are interpolated at the point of the
    // segment that the row's line of sight meets.
    void emit(Sample& near, Sample& far) {
        if (!far.valid) return;
        skyline_ = std::min(skyline_, far.row);
        // Row r is filled when r + 0.5 >= far.row; none above the horizon is unless far.row <= horizon - 0.5.
        if (far.row > horizon_ - 0.5) return;
        const int top = static_cast<int>(std::max(0.0, std::ceil(far.row - 0.5)));
        if (!near.valid && &near != &far) {
            flag_gap(top);
            return;
        }
        const bool want_shade = !tile_.view.empty();
        const double far_shade = want_shade ? shade_of(far) : 0.0;
        const double near_shade = want_shade && near.valid ? shade_of(near) : far_shade;
        const double span = near.row - far.row;
        const double per_row = near.valid && span > 0.0 ? 1.0 / span : 0.0;
        // Locals, not members, in the loop: its byte stores could alias any member, forcing reloads.
        const std::size_t base = static_cast<std::size_t>(slot_) * camera_.image_height;
        std::uint8_t* const view = want_shade ? tile_.view.data() + base : nullptr;
        float* const distances = tile_.distance.empty() ? nullptr : tile_.distance.data() + base;
        std::uint8_t* const classes = tile_.classes.empty() ? nullptr : tile_.classes.data() + base;
        std::uint8_t* const mask = tile_.mask.empty() ? nullptr : tile_.mask.data() + base;
        const double near_row = near.row, near_distance = near.distance;
        const double distance_span = far.distance - near.distance, shade_span = far_shade - near_shade;
        const double* const breaks = options_.breaks.data();
        const int end = horizon_;
        // The class is tracked, not searched: the top row's class is found
        // from the last emit's, as the march moves away only slowly, and rows
        // go down the image, so along this loop distance only falls.
        int d = class_hint_;
        const double top_distance =
            near_distance + (per_row > 0.0 ? std::clamp((near_row - (top + 0.5)) * per_row, 0.0, 1.0) : 1.0) *
                                distance_span;
        while (d < distance_classes - 1 && top_distance >= breaks[d]) ++d;
        for (int r = top; r < end; ++r) {
            const double t = per_row > 0.0 ? std::clamp((near_row - (r + 0.5)) * per_row, 0.0, 1.0) : 1.0;
            const double distance = near_distance + t * distance_span;
            while (d > 0 && distance < breaks[d - 1]) --d;
            if (view) {
                const double v = near_shade + t * shade_span;
                const int s = 1 + std::min(shade_classes - 1, static_cast<int>(v * (shade_classes / 256.0)));
                view[r] = static_cast<std::uint8_t>(distance_classes * s + d);
            }
            if (distances) distances[r] = static_cast<float>(distance);
            if (classes) classes[r] = static_cast<std::uint8_t>(d + 1);
            if (mask) mask[r] = 255;
            if (r == top) class_hint_ = d;
        }
        horizon_ = top;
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
        std::fill(plane.begin() + base + first, plane.begin() + base + end, value);
    }

    // Sky above the horizon: 16 grades by the elevation angle of the line of
    // sight, e = atan(y / sqrt(f^2 + x^2)) for film point (x, y), from the
    // horizontal (0) to the top of the image (15). Grade g starts at
    // e = g T / 16 (T the elevation of the image's top edge on the axis), so at
    // row H/2 - 0.5 - sqrt(f^2 + x^2) tan(g T / 16) / p.
    void finish_column(int column) {
        if (!tile_.view.empty()) {
            const double reach = std::hypot(camera_.focal_length_mm, film_x_) / camera_.pixel_mm();
            int end = horizon_;  // rows [start, end) take grade g
            for (int g = 0; g < distance_classes && end > 0; ++g) {
                int start = 0;
                if (g + 1 < distance_classes) {
                    const double row = half_height_ - 0.5 - reach * std::tan((g + 1) * top_angle_ / distance_classes);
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
    }

    // Copies the tile into the row-major outputs, a row at a time.
    template <typename T>
    void write_plane(const std::vector<T>& tile, T* out) const {
        if (tile.empty()) return;
        const int rows = camera_.image_height;
        const std::size_t width = camera_.image_width;
        const int n = static_cast<int>(tile_.columns.size());
        for (int r = 0; r < rows; ++r) {
            T* line = out + r * width;
            for (int k = 0; k < n; ++k) line[tile_.columns[k]] = tile[static_cast<std::size_t>(k) * rows + r];
        }
    }

    void write_out() const {
        write_plane(tile_.view, scene_.outputs->view);
        write_plane(tile_.distance, scene_.outputs->distance);
        write_plane(tile_.classes, scene_.outputs->classes);
        write_plane(tile_.mask, scene_.outputs->mask);
    }

    const Scene& scene_;
    const Pyramid& dem_;
    const Camera& camera_;
    const Options& options_;
    Tile tile_;
    double drop_factor_ = 0.0;
    double growth_ = 0.0;
    double min_step_ = 0.0;
    double half_height_ = 0.0;
    double top_angle_ = 0.0;
    int level_count_ = 1;
    double last_col_ = 0.0;  // samples beyond these DEM coordinates (or before -2) are off the DEM
    double last_row_ = 0.0;
    double level_scale_[max_levels] = {};
    double level_offset_[max_levels] = {};
    double level_max_step_[max_levels] = {};
    double level_from_[max_levels] = {};
    double knot_step_ = 1.0;
    double inverse_knot_step_ = 1.0;
    int segments_ = 1;
    int knots_ = 3;
    std::vector<double> knot_col_;
    std::vector<double> knot_row_;
    std::vector<double> bound_;
    int slot_ = 0;
    int level_ = 0;
    int class_hint_ = 0;      // distance class of the top row of the last fill
    double level_until_ = infinity;
    double sin_az_ = 0.0;
    double cos_az_ = 1.0;
    double scale_ = 1.0;
    double film_x_ = 0.0;
    int horizon_ = 0;
    double skyline_ = infinity;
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

Summary render(const Grid& dem, const Grid& shade, const FrameMap& map, const Camera& camera,
               const Options& options, const Outputs& outputs, Progress& progress) {
    validate(dem, shade, map, camera, options, outputs);
    double col = 0.0, row = 0.0;
    require(map.locate(0.0, 0.0, col, row), "observer: the observer is not on the frame map");
    const double ground = bilinear(dem, col, row);
    require(!std::isnan(ground), "observer: the DEM has no data under the observer; move the observer onto a "
                                 "cell with a height, or fill the DEM's gaps (gdal_fillnodata.py)");

    const int levels = options.level_of_detail ? max_levels : 1;
    const Pyramid dem_levels(dem, Reduce::Mean, levels);
    Pyramid shade_levels;
    if (outputs.view) shade_levels = Pyramid(shade, Reduce::Mean, dem_levels.levels());
    Pyramid highest;
    if (options.early_exit) highest = Pyramid(dem, Reduce::Max, max_levels);

    Scene scene;
    scene.dem = &dem_levels;
    scene.shade = outputs.view ? &shade_levels : nullptr;
    scene.highest = options.early_exit ? &highest : nullptr;
    scene.map = &map;
    scene.camera = &camera;
    scene.options = &options;
    scene.outputs = &outputs;
    scene.eye = ground + options.observer_height;

    Summary summary;
    summary.ground_height = ground;
    summary.levels = dem_levels.levels();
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

    auto work = [&]() {
        try {
            ColumnRenderer renderer(scene);
            while (!stop.load(std::memory_order_relaxed)) {
                const int task = next_task.fetch_add(1);
                if (task >= tasks) break;
                const std::vector<int> mine = task_columns(task, tasks, columns, options.column_order);
                renderer.run(mine, stop);
                columns_done.fetch_add(static_cast<int>(mine.size()), std::memory_order_relaxed);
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
    pool.reserve(threads);
    for (int i = 0; i < threads; ++i) pool.emplace_back(work);

    bool cancelled = false;
    std::exception_ptr report_failure;
    {
        std::unique_lock<std::mutex> lock(mutex);
        while (workers_finished < threads) {
            finished.wait_for(lock, std::chrono::milliseconds(50), [&] { return workers_finished == threads; });
            if (workers_finished == threads || cancelled) continue;
            lock.unlock();
            bool go_on = true;
            try {
                go_on = progress.report(static_cast<double>(columns_done.load()) / columns);
            } catch (...) {
                report_failure = std::current_exception();
                go_on = false;
            }
            lock.lock();
            if (!go_on) {
                cancelled = true;
                stop = true;
            }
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
