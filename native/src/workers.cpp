// The workers of a render and its entry points. render() and render_levels() check their
// arguments, find the ground under the observer (the bilinear height at its DEM position), build the
// levels of detail (mean levels, and max levels for the shortcuts) and the distance schedule, and
// hand the scene to the workers. The workers claim tasks of columns_per_task columns, render them
// with a ColumnRenderer each (march.cpp) and write them out as tiles; the calling thread renders
// tiles too, as its caches hold the inputs, and reports progress between its columns.
#include "perspective/render.hpp"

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

#include "column_renderer.hpp"
#include "hillshade.hpp"
#include "row_bands.hpp"
#include "schedule.hpp"
#include "scene.hpp"
#include "tiles.hpp"
#include "validate.hpp"

namespace perspective {

using internal::columns_per_task;
using internal::ColumnRenderer;
using internal::DistanceSchedule;
using internal::levels_within_reach;
using internal::max_levels;
using internal::require;
using internal::Scene;
using internal::task_columns;
using internal::validate;

namespace {

constexpr int tasks_per_claim = 4;  // tasks a worker takes at a time, at most: 128 adjacent columns,
                                    // so that workers rarely write the same cache lines of a row
                                    // (claims shrink to one task near the end, for the balance)

// Writes a zero into every 4 KiB of elements [begin, end) of `plane` (if any), so that the system
// maps and zeroes its pages there; the renderers write every element afterwards.
template <typename T>
void touch_pages(T* plane, std::size_t begin, std::size_t end) {
    if (plane == nullptr || begin >= end) return;
    constexpr std::size_t stride = 4096 / sizeof(T);
    for (std::size_t i = begin; i < end; i += stride) plane[i] = T{};
    plane[end - 1] = T{};
}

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

// The highest known height of the grids scanned, and whether any of them holds nodata.
struct HeightScan {
    float top = -std::numeric_limits<float>::infinity();
    bool nodata = false;

    void add(const Grid& grid) {
        const std::size_t cells = static_cast<std::size_t>(grid.rows) * grid.cols;
        // In locals, which the grid's floats cannot alias.
        float highest = top;
        bool missing = nodata;
        for (std::size_t k = 0; k < cells; ++k) {
            const float z = grid.data[k];
            if (std::isfinite(z)) {
                highest = std::max(highest, z);
            } else {
                missing = true;
            }
        }
        top = highest;
        nodata = missing;
    }

    void merge(const HeightScan& other) {
        top = std::max(top, other.top);
        nodata = nodata || other.nodata;
    }

    // The height nodata stands for: the caller's (Options::nodata_top), else the highest scanned.
    void take_top(const Options& options) {
        if (!std::isnan(options.nodata_top)) top = static_cast<float>(options.nodata_top);
    }
};

// The max levels of `grid`: with nodata, each nodata node counts as the nodata height (scan.top), so
// that the shortcuts (skips, early exit, crest tests) never pass over nodata that could hide a view.
Pyramid max_levels_of(const Grid& grid, const HeightScan& scan) {
    return scan.nodata ? Pyramid(grid, scan.top, max_levels) : Pyramid(grid, Reduce::Max, max_levels);
}

// What render and render_levels set alike in the scene: the geometry, the outputs, the eye
// and the nodata height; the caller adds the levels and the schedule.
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

// Renders the scene set up by render or render_levels (eye, levels and frame set) on the workers.
Summary render_scene(const Scene& scene, double ground, const Camera& camera, const Options& options,
                     const Outputs& outputs, Progress& progress) {
    if (outputs.profile) {  // every column empty; storage a caller kept from an earlier render is reused
        outputs.profile->distance.resize(camera.image_width);
        outputs.profile->tangent.resize(camera.image_width);
        for (auto& column : outputs.profile->distance) column.clear();
        for (auto& column : outputs.profile->tangent) column.clear();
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
    scan.take_top(options);
    Pyramid max_heights;
    if (options.early_exit || options.refine_peaks) max_heights = max_levels_of(dem, scan);

    const DistanceSchedule schedule(options, camera, map, dem_levels.levels());
    Scene scene = common_scene(map, camera, options, outputs, ground, scan, dem.cols, dem.rows);
    scene.schedule = &schedule;
    scene.dem = &dem_levels;
    scene.shade = outputs.view ? &shade_levels : nullptr;
    scene.max_heights = options.early_exit || options.refine_peaks ? &max_heights : nullptr;
    return render_scene(scene, ground, camera, options, outputs, progress);
}


Summary render_levels(const Pyramid& dem, const Pyramid* shade, int frame_cols, int frame_rows, const FrameMap& map,
                      const Camera& camera, const Options& options, const Outputs& outputs, Progress& progress,
                      const std::vector<HillshadeOptions>* shade_light) {
    require(dem.levels() >= 1, "dem: needs at least one level");
    // A hillshade computed where it is read has the DEM's grid: level 0 stands in for its shape.
    const Grid shade0 = shade ? shade->level(0) : shade_light ? dem.level(0) : Grid{};
    validate(dem.level(0), shade0, map, camera, options, outputs);
    require(dem.levels() <= max_levels, "dem: too many levels of detail");
    require(frame_cols >= 1 && frame_rows >= 1, "dem: the frame needs at least one cell");
    for (int k = 0; k < dem.levels(); ++k) {
        const Grid& grid = dem.level(k);
        require(grid.data != nullptr && grid.rows >= 1 && grid.cols >= 1, "dem: every level needs at least one cell");
        if (outputs.view && shade != nullptr) {
            require(shade->levels() == dem.levels() && shade->level(k).rows == grid.rows &&
                        shade->level(k).cols == grid.cols,
                    "shade: every level of the hillshade must have the shape of the DEM's");
        }
    }
    std::vector<internal::HillshadeModel> shade_models;
    if (outputs.view && shade == nullptr) {
        require(shade_light != nullptr && static_cast<int>(shade_light->size()) == dem.levels(),
                "shade: give the hillshade of every level, or the light and the cell vectors of every level");
        for (const HillshadeOptions& light : *shade_light) {
            const double det = internal::HillshadeModel::determinant(light);
            require(std::isfinite(det) && det != 0.0, "shade: a level's cell vectors must not be parallel");
            shade_models.emplace_back(light);
        }
    }
    const double ground = observer_ground(dem.level(0), map, dem.origin_col(0), dem.origin_row(0), frame_cols, frame_rows);
    // The levels are read, not built, so no max levels of level 0 cover the coarser ones: each level
    // gets max levels of its own grid, which bound exactly what the samples read there (a bilinear
    // read of level k never exceeds the highest of its nodes), for the shortcuts that need an upper
    // bound of the terrain (skips of hidden stretches, early exit, the crest tests). With nodata,
    // the nodata height (the caller's nodata_top, else the highest known height of all levels)
    // stands in for nodata in the max levels.
    // The levels are scanned, then their max levels built, a level at a time on the render's threads.
    const int count = dem.levels();
    std::vector<HeightScan> scans(static_cast<std::size_t>(count));
    internal::in_row_bands(count, 1, [&] {
        return [&](int first, int last) {
            for (int k = first; k < last; ++k) scans[k].add(dem.level(k));
        };
    }, options.threads);
    HeightScan scan;
    for (const HeightScan& level_scan : scans) scan.merge(level_scan);
    scan.take_top(options);
    DistanceSchedule schedule(options, camera, map, dem.levels());
    for (int k = 0; k < dem.levels(); ++k) {
        schedule.origin_col[k] = dem.origin_col(k);
        schedule.origin_row[k] = dem.origin_row(k);
    }
    std::vector<Pyramid> level_max(static_cast<std::size_t>(dem.levels()));
    Scene scene = common_scene(map, camera, options, outputs, ground, scan, frame_cols, frame_rows);
    if (options.early_exit || options.refine_peaks) {
        internal::in_row_bands(count, 1, [&] {
            return [&](int first, int last) {
                for (int k = first; k < last; ++k) {
                    level_max[k] = max_levels_of(dem.level(k), scan);
                }
            };
        }, options.threads);
        const Grid& base = dem.level(0);
        if (count == 1 && dem.origin_col(0) == 0 && dem.origin_row(0) == 0 && base.cols == frame_cols &&
            base.rows == frame_rows) {
            scene.max_heights = &level_max[0];  // one level over the whole frame: render's base, and its bounds
        } else {
            for (int k = 0; k < count; ++k) scene.level_max[k] = &level_max[k];
        }
    }
    scene.schedule = &schedule;
    scene.dem = &dem;
    scene.shade = outputs.view ? shade : nullptr;
    scene.shade_models = outputs.view && shade == nullptr ? shade_models.data() : nullptr;
    return render_scene(scene, ground, camera, options, outputs, progress);
}

}  // namespace perspective
