// schedule.hpp: the distance schedule's steps, levels and per-step constants, by hand.
// The camera's pixel subtends p / f = (36 / 1000) / 36 = 0.001 rad.
#include <cmath>
#include <vector>

#include "../src/schedule.hpp"
#include "check.hpp"

using perspective::Camera;
using perspective::FrameMap;
using perspective::Options;
using perspective::Schedule;
using perspective::internal::DistanceSchedule;
using perspective::internal::level_start;
using perspective::internal::levels_within_reach;
using perspective::internal::ScheduleStep;

namespace {

Camera thousandth_camera() {
    Camera camera;
    camera.focal_length_mm = 36.0;
    camera.film_width_mm = 36.0;
    camera.image_width = 1000;
    return camera;
}

// Only the step (100 m) of the frame map matters to the schedule.
FrameMap lattice_of_100m() {
    FrameMap map;
    map.step = 100.0;
    return map;
}

}  // namespace

// d_k = cell 2^k / (lod_pixels p / f): with 30 m cells, 0.001 rad and lod_pixels 1,
// d_1 = 60 / 0.001 = 60000 m and d_2 = 120000 m; d_0 = 0.
TEST(level_k_serves_from_its_cell_over_a_pixel_footprint) {
    Options options;
    options.cell_size = 30.0;
    options.lod_pixels = 1.0;
    CHECK_NEAR(level_start(options, 0.001, 0), 0.0, 0.0);
    CHECK_NEAR(level_start(options, 0.001, 1), 60000.0, 1e-9);
    CHECK_NEAR(level_start(options, 0.001, 2), 120000.0, 1e-9);
    options.lod_pixels = 2.0;  // halves them: 30000 m
    CHECK_NEAR(level_start(options, 0.001, 1), 30000.0, 1e-9);
    // A reach of 100 km reads levels 0 and 1 (d_2 = 120 km lies beyond); 200 km also level 2.
    options.lod_pixels = 1.0;
    options.reach = 100000.0;
    CHECK(levels_within_reach(options, thousandth_camera()) == 2);
    options.reach = 200000.0;
    CHECK(levels_within_reach(options, thousandth_camera()) == 3);
    options.level_of_detail = false;
    CHECK(levels_within_reach(options, thousandth_camera()) == 1);
}

// Exponential: g = max(8 * 0.001, 0.0075) = 0.008; the longest step at level 0 is 0.5 * 30 = 15 m,
// at level 1 30 m; min_step 0.05 m. d' = d + clamp(g d, 0.05, longest).
TEST(exponential_steps_grow_with_distance_between_min_step_and_the_longest) {
    Options options;
    options.cell_size = 30.0;
    options.reach = 100000.0;
    const DistanceSchedule schedule(options, thousandth_camera(), lattice_of_100m(), 2);
    CHECK_NEAR(schedule.first(), 0.05, 0.0);
    CHECK_NEAR(schedule.after(0.05), 0.1, 1e-15);         // g d = 0.0004 < 0.05: min_step
    CHECK_NEAR(schedule.after(10.0), 10.08, 1e-12);       // g d = 0.08
    CHECK_NEAR(schedule.after(1000.0), 1008.0, 1e-12);    // g d = 8
    CHECK_NEAR(schedule.after(5000.0), 5015.0, 1e-12);    // g d = 40 > 15: level 0's longest
    CHECK_NEAR(schedule.after(70000.0), 70030.0, 1e-9);   // level 1 (d >= 60000): its longest, 30
    CHECK_NEAR(schedule.after(99990.0), 100000.0, 0.0);   // the reach is the last distance
    CHECK(schedule.level_at(59999.0) == 0);
    CHECK(schedule.level_at(60000.0) == 1);
    // The table runs from the first distance to the reach, each entry after() the one before.
    CHECK(!schedule.table.empty());
    CHECK_NEAR(schedule.table.front().distance, 0.05, 0.0);
    CHECK_NEAR(schedule.table.back().distance, 100000.0, 0.0);
    CHECK_NEAR(schedule.table[1].distance, 0.1, 1e-15);
}

// Uniform: every step level 0's longest, 15 m: 0.05, 15.05, 30.05, ...
TEST(uniform_steps_are_the_longest_step) {
    Options options;
    options.cell_size = 30.0;
    options.reach = 100.0;
    options.schedule = Schedule::Uniform;
    const DistanceSchedule schedule(options, thousandth_camera(), lattice_of_100m(), 1);
    CHECK_NEAR(schedule.after(0.05), 15.05, 1e-12);
    CHECK_NEAR(schedule.after(30.05), 45.05, 1e-12);
    // 0.05 + 6 * 15 = 90.05, then the reach: 8 entries.
    CHECK(schedule.table.size() == 8);
}

// Step at 250 m on a 100 m lattice: knot floor(2.5) = 2, fraction 0.5, 1/d = 0.004. With k = 0 and
// R = 500000 m the drop is d^2 / 2R = 62500 / 1e6 = 0.0625 m. At the reach (1000 m): segments =
// ceil(1000 / 100) = 10, knots = 12 (one spare), and g = 10 is not below knots - 2 = 10, so the knot
// is 10 with fraction 0.
TEST(a_step_carries_its_inverse_drop_knot_and_level) {
    Options options;
    options.reach = 1000.0;
    options.refraction = 0.0;
    options.earth_radius = 500000.0;
    const DistanceSchedule schedule(options, thousandth_camera(), lattice_of_100m(), 1);
    CHECK(schedule.segments == 10);
    CHECK(schedule.knots == 12);
    CHECK_NEAR(schedule.drop_factor, 1e-6, 1e-21);
    const ScheduleStep s = schedule.step(250.0);
    CHECK_NEAR(s.inverse, 0.004, 1e-18);
    CHECK_NEAR(s.drop, 0.0625, 1e-16);
    CHECK(s.knot == 2);
    CHECK_NEAR(s.fraction, 0.5, 1e-15);
    CHECK(s.level == 0);
    const ScheduleStep at_reach = schedule.step(1000.0);
    CHECK(at_reach.knot == 10);
    CHECK_NEAR(at_reach.fraction, 0.0, 0.0);
    // Without curvature there is no drop.
    options.curvature = false;
    const DistanceSchedule flat(options, thousandth_camera(), lattice_of_100m(), 1);
    CHECK_NEAR(flat.step(250.0).drop, 0.0, 0.0);
}
