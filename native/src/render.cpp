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
constexpr int golden_iterations = 16;                  // shrinks a bracket to 0.618^16 = 5e-4 of its width
constexpr double refine_margin_rows = 2.0;             // crests this close below the skyline are refined too
constexpr int columns_per_task = 16;                   // neighbouring columns a worker takes at once

// One terrain sample along a column.
struct Sample {
    double distance = 0.0;  // map distance from the observer, metres
    double row = infinity;  // continuous image row it projects to; +inf when there is no terrain
    double dem_col = 0.0;   // where it lies on the DEM grid
    double dem_row = 0.0;
    double shade = -1.0;    // brightness, read on first use; -1 until then
    bool valid = false;     // terrain was found there
};

// Upper bound of tan(elevation) over map distances t in [d, D] of terrain no
// higher than `rise` above the eye: max of e(t) = rise / t - c t, where
// c = (1 - k) / 2R. For rise >= 0 e decreases, so the bound is e(d); for
// rise < 0 e peaks at t* = sqrt(-rise / c).
double elevation_bound(double rise, double c, double d, double reach) {
    double t = d;
    if (rise < 0.0) {
        t = c > 0.0 ? std::sqrt(-rise / c) : reach;
        t = std::clamp(t, d, reach);
    }
    return rise / t - c * t;
}

class ColumnRenderer {
public:
    ColumnRenderer(const Grid& dem, const Grid& shade, const FrameMap& map, const Camera& camera,
                   const Options& options, const Outputs& outputs, double eye_height, double highest)
        : dem_(dem), shade_(shade), map_(map), camera_(camera), options_(options), outputs_(outputs),
          eye_(eye_height), highest_(highest) {
        drop_factor_ = options.curvature ? (1.0 - options.refraction) / (2.0 * options.earth_radius) : 0.0;
        growth_ = options.growth > 0.0 ? options.growth : camera.pixel_mm() / camera.focal_length_mm;
        max_step_ = options.max_step > 0.0 ? options.max_step : 0.5 * options.cell_size;
        min_step_ = std::min(options.min_step, max_step_);
        half_height_ = 0.5 * camera.image_height;
        top_angle_ = std::atan(half_height_ * camera.pixel_mm() / camera.focal_length_mm);
    }

    void run(int column) {
        column_ = column;
        const double theta = camera_.column_angle(column);
        const double azimuth = camera_.azimuth + theta;
        sin_az_ = std::sin(azimuth);
        cos_az_ = std::cos(azimuth);
        scale_ = camera_.focal_length_mm / (camera_.pixel_mm() * std::cos(theta));
        film_x_ = camera_.column_film_x(column);
        horizon_ = camera_.image_height;
        skyline_ = infinity;
        march();
        finish_column();
    }

    double samples() const { return samples_; }

private:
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
            if (options_.refine_peaks && last.valid && current.valid && next.valid && current.row < last.row &&
                current.row <= next.row && current.row < skyline_ + refine_margin_rows) {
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
            if (!stepped) last = current;
            if (!more || done(next)) break;
            current = next;
        }
    }

    double next_distance(double d) const {
        double step = max_step_;
        if (options_.schedule == Schedule::Exponential) step = std::clamp(growth_ * d, min_step_, max_step_);
        return std::min(d + step, options_.max_distance);
    }

    Sample evaluate(double d) {
        ++samples_;
        Sample s;
        s.distance = d;
        if (!map_.locate(d * sin_az_, d * cos_az_, s.dem_col, s.dem_row)) {
            outside_ = true;
            return s;
        }
        outside_ = s.dem_col < -2.0 || s.dem_row < -2.0 || s.dem_col > dem_.cols + 1.0 || s.dem_row > dem_.rows + 1.0;
        const float z = bilinear(dem_, s.dem_col, s.dem_row);
        if (std::isnan(z)) return s;
        const double rise = z - eye_ - drop_factor_ * d * d;
        s.row = half_height_ - scale_ * rise / d;
        s.valid = true;
        return s;
    }

    // True once nothing beyond `next` can show in this column: the column is
    // full up to the top of the image, the march has left the DEM, or even the
    // highest terrain of the DEM, curved down, would stay below the skyline.
    bool done(const Sample& next) const {
        if (!options_.early_exit) return false;
        if (skyline_ <= 0.0 || outside_) return true;
        const double bound = elevation_bound(highest_ - eye_, drop_factor_, next.distance, options_.max_distance);
        return half_height_ - scale_ * bound >= skyline_;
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
            const float v = bilinear(shade_, s.dem_col, s.dem_row);
            s.shade = std::isnan(v) ? 0.0 : std::clamp(static_cast<double>(v), 0.0, 255.0);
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
        const int top = static_cast<int>(std::max(0.0, std::ceil(far.row - 0.5)));
        if (top >= horizon_) return;
        const bool want_shade = outputs_.view != nullptr;
        const double far_shade = want_shade ? shade_of(far) : 0.0;
        const double near_shade = want_shade && near.valid ? shade_of(near) : far_shade;
        const double span = near.row - far.row;
        const int width = camera_.image_width;
        for (int r = top; r < horizon_; ++r) {
            double t = 1.0;
            if (near.valid && span > 0.0) t = std::clamp((near.row - (r + 0.5)) / span, 0.0, 1.0);
            const double distance = near.distance + t * (far.distance - near.distance);
            const std::size_t k = static_cast<std::size_t>(r) * width + column_;
            const int d = distance_class(distance);
            if (outputs_.view) {
                const double v = near_shade + t * (far_shade - near_shade);
                const int s = 1 + std::min(shade_classes - 1, static_cast<int>(v * shade_classes / 256.0));
                outputs_.view[k] = static_cast<std::uint8_t>(distance_classes * s + d);
            }
            if (outputs_.distance) outputs_.distance[k] = static_cast<float>(distance);
            if (outputs_.classes) outputs_.classes[k] = static_cast<std::uint8_t>(d + 1);
        }
        horizon_ = top;
    }

    int distance_class(double distance) const {
        const auto& b = options_.breaks;
        return static_cast<int>(std::upper_bound(b.begin(), b.end(), distance) - b.begin());
    }

    // Sky above the horizon: 16 grades by the elevation angle of the line of
    // sight, atan(y / sqrt(f^2 + x^2)) for film point (x, y), from the
    // horizontal (0) to the top of the image (15).
    void finish_column() {
        const int width = camera_.image_width;
        const double p = camera_.pixel_mm();
        const double reach = std::hypot(camera_.focal_length_mm, film_x_);
        for (int r = 0; r < horizon_; ++r) {
            const std::size_t k = static_cast<std::size_t>(r) * width + column_;
            if (outputs_.view) {
                const double elevation = std::atan((half_height_ - (r + 0.5)) * p / reach);
                const int grade = std::clamp(static_cast<int>(distance_classes * elevation / top_angle_), 0,
                                             distance_classes - 1);
                outputs_.view[k] = static_cast<std::uint8_t>(grade);
            }
            if (outputs_.distance) outputs_.distance[k] = NAN;
            if (outputs_.classes) outputs_.classes[k] = 0;
        }
        if (outputs_.skyline) {
            outputs_.skyline[column_] = std::clamp(skyline_, 0.0, static_cast<double>(camera_.image_height));
        }
    }

    const Grid& dem_;
    const Grid& shade_;
    const FrameMap& map_;
    const Camera& camera_;
    const Options& options_;
    const Outputs& outputs_;
    const double eye_;
    const double highest_;
    double drop_factor_ = 0.0;
    double growth_ = 0.0;
    double min_step_ = 0.0;
    double max_step_ = 0.0;
    double half_height_ = 0.0;
    double top_angle_ = 0.0;
    int column_ = 0;
    double sin_az_ = 0.0;
    double cos_az_ = 1.0;
    double scale_ = 1.0;
    double film_x_ = 0.0;
    int horizon_ = 0;
    double skyline_ = infinity;
    bool outside_ = false;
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
    require(map.col != nullptr && map.row != nullptr && map.nx >= 2 && map.ny >= 2 && map.step > 0.0,
            "frame map: needs at least 2 x 2 lattice points and a positive step");
    require(camera.focal_length_mm > 0.0 && std::isfinite(camera.focal_length_mm),
            "focal_length: must be a positive number of millimetres");
    require(camera.film_width_mm > 0.0 && std::isfinite(camera.film_width_mm),
            "film_width: must be a positive number of millimetres");
    require(camera.image_width >= 1 && camera.image_height >= 1, "image_width: the image needs at least one pixel");
    require(std::isfinite(camera.azimuth), "azimuth: must be a finite angle");
    require(options.max_distance > 0.0 && std::isfinite(options.max_distance),
            "max_distance: must be a positive number of metres");
    require(std::isfinite(options.observer_height), "observer_height: must be a finite number of metres");
    require(std::isfinite(options.refraction), "refraction: must be a finite coefficient");
    require(options.earth_radius > 0.0, "earth_radius: must be positive");
    require(options.min_step > 0.0, "min_step: must be a positive number of metres");
    require(options.growth >= 0.0 && options.max_step >= 0.0, "growth, max_step: must not be negative");
    require(options.cell_size > 0.0 || options.max_step > 0.0, "cell_size: must be positive");
    require(options.threads >= 0, "threads: must be 0 (all cores) or more");
    for (std::size_t i = 1; i < options.breaks.size(); ++i) {
        require(options.breaks[i] > options.breaks[i - 1], "distance_breaks: must increase strictly");
    }
}

double highest_height(const Grid& dem) {
    double highest = -infinity;
    const std::size_t n = static_cast<std::size_t>(dem.rows) * dem.cols;
    for (std::size_t i = 0; i < n; ++i) {
        if (dem.data[i] > highest) highest = dem.data[i];
    }
    return highest;
}

}  // namespace

Summary render(const Grid& dem, const Grid& shade, const FrameMap& map, const Camera& camera,
               const Options& options, const Outputs& outputs, Progress& progress) {
    validate(dem, shade, map, camera, options, outputs);
    double col = 0.0, row = 0.0;
    require(map.locate(0.0, 0.0, col, row), "observer: the observer is not on the frame map");
    const float ground = bilinear(dem, col, row);
    require(!std::isnan(ground), "observer: the DEM has no data under the observer");

    Summary summary;
    summary.ground_height = ground;
    const double eye = ground + options.observer_height;
    const double highest = highest_height(dem);
    const int columns = camera.image_width;
    int threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
    threads = std::clamp(threads, 1, std::max(1, (columns + columns_per_task - 1) / columns_per_task));

    std::atomic<int> next_task{0};
    std::atomic<int> columns_done{0};
    std::atomic<bool> stop{false};
    std::mutex mutex;
    std::condition_variable finished;
    int workers_finished = 0;
    double samples = 0.0;
    std::exception_ptr failure;

    auto work = [&]() {
        ColumnRenderer renderer(dem, shade, map, camera, options, outputs, eye, highest);
        try {
            while (!stop.load(std::memory_order_relaxed)) {
                const int first = next_task.fetch_add(columns_per_task);
                if (first >= columns) break;
                const int last = std::min(columns, first + columns_per_task);
                for (int c = first; c < last && !stop.load(std::memory_order_relaxed); ++c) {
                    renderer.run(c);
                    columns_done.fetch_add(1, std::memory_order_relaxed);
                }
            }
        } catch (...) {
            std::lock_guard<std::mutex> lock(mutex);
            if (!failure) failure = std::current_exception();
            stop = true;
        }
        std::lock_guard<std::mutex> lock(mutex);
        samples += renderer.samples();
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
