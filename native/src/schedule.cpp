// The distance schedule of a render (schedule.hpp): the levels of detail within the reach, and
// the table of every distance d_0 = min(min_step, D), d_{n+1} = DistanceSchedule::after(d_n).
#include "schedule.hpp"

namespace perspective::internal {

int levels_within_reach(const Options& options, const Camera& camera) {
    if (!options.level_of_detail) return 1;
    const double pixel_angle = camera.pixel_mm() / camera.focal_length_mm;
    int levels = 1;
    while (levels < max_levels && level_start(options, pixel_angle, levels) <= options.reach) ++levels;
    return levels;
}

DistanceSchedule::DistanceSchedule(const Options& options, const Camera& camera, const FrameMap& map, int levels)
    : options_(options) {
    drop_factor = options.curvature ? earth_drop_factor(options.refraction, options.earth_radius) : 0.0;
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
    segments = std::max(1, static_cast<int>(std::ceil(options.reach / knot_step)));
    knots = segments + 2;
    double d = first();
    std::size_t count = 1;
    while (d < options.reach && count <= max_table_steps) {
        d = after(d);
        ++count;
    }
    if (count <= max_table_steps) {
        table.reserve(count);
        d = first();
        table.push_back(step(d));
        while (d < options.reach) {
            d = after(d);
            table.push_back(step(d));
        }
    }
}

}  // namespace perspective::internal

int perspective::levels_of_detail(const Options& options, const Camera& camera) {
    return internal::levels_within_reach(options, camera);
}
