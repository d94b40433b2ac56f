// bounds.hpp: the elevation bound, its row, the max levels over a box and the exact hidden-stretch
// test, each by hand.
#include <cmath>
#include <limits>
#include <vector>

#include "check.hpp"
#include "../src/schedule.hpp"
#include "path_fixture.hpp"

using perspective::Grid;
using perspective::Pyramid;
using perspective::Reduce;
using perspective::internal::ColumnProjection;
using perspective::internal::elevation_bound;
using perspective::internal::MaxHeightBound;
using perspective::internal::row_bound;
using perspective::internal::Scene;
using perspective::internal::StretchTest;

// e(t) = rise / t - c t over [a, b].
// rise 100, c = 1e-6 on [1000, 2000]: e falls, so e(1000) = 0.1 - 0.001 = 0.099.
// rise -100, c = 1e-6: e peaks at t* = sqrt(100 / 1e-6) = 10000, e = -0.01 - 0.01 = -0.02; on [1000, 5000]
// the peak is clamped to 5000: -0.02 - 0.005 = -0.025. Without curvature (c = 0) it is e(b) = -100 / 2000.
TEST(elevation_bound_is_the_highest_tangent_of_terrain_no_higher_than_rise) {
    CHECK_NEAR(elevation_bound(100.0, 1e-6, 1000.0, 2000.0), 0.099, 1e-15);
    CHECK_NEAR(elevation_bound(-100.0, 1e-6, 1000.0, 20000.0), -0.02, 1e-15);
    CHECK_NEAR(elevation_bound(-100.0, 1e-6, 1000.0, 5000.0), -0.025, 1e-15);
    CHECK_NEAR(elevation_bound(-100.0, 0.0, 1000.0, 2000.0), -0.05, 1e-15);
    CHECK_NEAR(elevation_bound(-100.0, 1e-6, 20000.0, 30000.0), -0.025, 1e-15);  // peak before a: e(a) = -0.005 - 0.02
}

// row = H/2 - s e: with H/2 = 400, s = 1000 and the eye at 50 m, terrain no higher than 150 m
// (rise 100) on [1000, 2000] with c = 1e-6 shows at row 400 - 1000 * 0.099 = 301 at most.
TEST(row_bound_projects_the_elevation_bound) {
    ColumnProjection projection;
    projection.half_height = 400.0;
    projection.scale = 1000.0;
    projection.eye = 50.0;
    projection.drop_factor = 1e-6;
    CHECK_NEAR(row_bound(projection, 150.0, 1000.0, 2000.0), 301.0, 1e-12);
    CHECK_NEAR(projection.tangent(301.0), 0.099, 1e-15);
}

// A 4 x 4 grid z = 4 i + j (0..15); its max level 1 is 5, 7 / 13, 15 (each 2 x 2 block's top).
// The box [0.2, 0.8]^2 read at level 0 touches nodes 0..1 each way: max(0, 1, 4, 5) = 5.
// Columns [0.2, 2.8] touch nodes 0..3 (rows 0..1): 4 wide, so level 1's nodes (0, 0..1): max(5, 7) = 7.
// Read at level 1 a box reaches 2^2 = 4 nodes further each way: the whole grid, 15.
// A box off the grid bounds nothing: -inf.
TEST(max_height_bound_takes_the_max_levels_over_the_nodes_a_read_can_touch) {
    std::vector<float> z(16);
    for (int k = 0; k < 16; ++k) z[k] = static_cast<float>(k);
    const Grid grid{z.data(), 4, 4};
    const Pyramid max_levels(grid, Reduce::Max, 12);
    Scene scene;
    scene.max_heights = &max_levels;
    const MaxHeightBound heights(scene);
    CHECK(heights.available());
    CHECK_NEAR(heights.top_in_box(0.2, 0.8, 0.2, 0.8, 0, 0), 5.0, 0.0);
    CHECK_NEAR(heights.top_in_box(0.2, 2.8, 0.2, 0.8, 0, 0), 7.0, 0.0);
    CHECK_NEAR(heights.top_in_box(0.2, 0.8, 0.2, 0.8, 0, 1), 15.0, 0.0);
    CHECK_NEAR(heights.top_in_box(10.0, 11.0, 10.0, 11.0, 0, 0), -std::numeric_limits<double>::infinity(), 0.0);
    CHECK_NEAR(MaxHeightBound::top_of_nodes(max_levels, 1, 0, 1, 1, 1, NAN), 15.0, 0.0);
}

// Levels read apart, each with the max levels of its own grid. Level 0: the 4 x 4 grid z = 4 i + j
// at frame node (0, 0). Level 1: a 3 x 3 grid of 100 + 3 i + j from its node (1, 1) on, so its
// node (i, j) stands at level-0 coordinates (2 (j + 1) + 0.5, 2 (i + 1) + 0.5).
// - The box [0.2, 0.8]^2 read at level 0 alone: nodes 0..1 of level 0, 5.
// - The box [2.6, 2.9] x [2.6, 2.9] read at level 1: level-1 coordinates (2.6 - 0.5) / 2 - 1 = 0.05
//   to 0.2, nodes 0..1 each way: max(100, 101, 103, 104) = 104.
// - The same box read at levels 0 and 1: level 0's nodes 2..3 (max 15) and level 1's, 104.
// - Read at level 1 where level 1's grid does not reach (level-0 column 0.2: level-1 column -1.15):
//   nothing is known, +inf.
TEST(max_height_bound_of_levels_read_apart_takes_each_levels_own_nodes) {
    std::vector<float> z0(16), z1(9);
    for (int k = 0; k < 16; ++k) z0[k] = static_cast<float>(k);
    for (int k = 0; k < 9; ++k) z1[k] = static_cast<float>(100 + k);
    const Pyramid dem(std::vector<Grid>{Grid{z0.data(), 4, 4}, Grid{z1.data(), 3, 3}}, {0, 1}, {0, 1});
    const Pyramid max0(dem.level(0), Reduce::Max, 12), max1(dem.level(1), Reduce::Max, 12);
    const perspective::Options options;
    perspective::Camera camera;
    camera.image_width = 1000;
    perspective::FrameMap map;
    map.step = 100.0;  // only the lattice's step and the camera's pixel angle matter to the schedule
    const perspective::internal::DistanceSchedule schedule(options, camera, map, 2);
    Scene scene;
    scene.dem = &dem;
    scene.schedule = &schedule;
    scene.level_max[0] = &max0;
    scene.level_max[1] = &max1;
    const MaxHeightBound heights(scene);
    CHECK(heights.available());
    CHECK_NEAR(heights.top_in_box(0.2, 0.8, 0.2, 0.8, 0, 0), 5.0, 0.0);
    CHECK_NEAR(heights.top_in_box(2.6, 2.9, 2.6, 2.9, 1, 1), 104.0, 0.0);
    CHECK_NEAR(heights.top_in_box(2.6, 2.9, 2.6, 2.9, 0, 1), 104.0, 0.0);
    CHECK_NEAR(heights.top_in_box(2.6, 2.9, 2.6, 2.9, 0, 0), 15.0, 0.0);
    CHECK(heights.top_in_box(0.2, 0.8, 0.2, 0.8, 0, 1) == std::numeric_limits<double>::infinity());
}

// Flat ground at 0 m, the eye at 10 m, no curvature, H/2 = 400, s = 1000: at distance d the ground's
// row is 400 + 10000 / d (tangent -10 / d). Along row 0.5 from col 0.25 (a 2 x 4 grid), d = 1..2
// crosses column line 2 at d = 1.75. Hidden below row 1000 (e = -0.6): -10 + 0.6 d < 0 all along.
// Below row 6000 (e = -5.6): -10 + 5.6 d < 0 only for d < 1.786, so the piece [1, 1.75] is hidden
// and [1.75, 2] is not: not hidden, hidden up to 1.75.
TEST(stretch_test_finds_the_surface_below_a_row_exactly) {
    const PathFixture f({0, 0, 0, 0, 0, 0, 0, 0}, 2, 4, 0.25, 1.0, 0.5, 0.0, 10.0);
    const MaxHeightBound heights(f.scene);  // no max levels: the exact walk decides alone
    const StretchTest stretch(f.scene, f.path, f.walk, heights, f.projection);
    const auto start = f.schedule.step(1.0), end = f.schedule.step(2.0);
    CHECK(stretch.test(start, end, 1000.0).hidden);
    const auto partly = stretch.test(start, end, 6000.0);
    CHECK(!partly.hidden);
    CHECK_NEAR(partly.hidden_up_to, 1.75, 1e-12);
}
