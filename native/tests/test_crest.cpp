// crest.hpp: a crest located exactly on the bilinear surface, by golden section where the walk
// cannot decide, and the end of the terrain by bisection, on one cell worked by hand.
//
// The cell z00 = 0, z01 = 2, z10 = 2, z11 = 0 (twist x = -4) on the diagonal col = row = d, the eye
// at 1 m, no curvature: q(d) = z - eye = -1 + 4d - 4d^2, and the tangent of the elevation
//   t(d) = q / d = -1/d + 4 - 4d,  t'(d) = 1/d^2 - 4 = 0 at d = 0.5,  t(0.5) = 0,
// so the crest stands at 0.5 m, at row H/2 - s t = 400. The walk's formula from da = 0.1:
// f0 = q(0.1) = -0.64, f1 = q'(0.1) = 3.2, f2 = -4, d^2 = 0.01 + (-0.64 - 0.32) / -4 = 0.25.
#include <cmath>

#include "../src/crest.hpp"
#include "check.hpp"
#include "path_fixture.hpp"

using perspective::internal::CrestLocator;
using perspective::internal::MaxHeightBound;
using perspective::internal::Sampler;
using perspective::internal::TerrainSample;

namespace {

struct CrestFixture {
    PathFixture f{{0, 2, 2, 0}, 2, 2, 0.0, 1.0, 0.0, 1.0, 1.0};
    MaxHeightBound heights{f.scene};
    Sampler sampler{f.scene, f.path, f.projection, f.bound, f.extent};
    CrestLocator crest{f.scene, f.path, f.walk, heights, f.projection, sampler};
};

}  // namespace

TEST(exact_crest_is_where_the_tangent_of_elevation_peaks) {
    CrestFixture c;
    double best = 0.0;
    CHECK(c.crest.exact_crest(0.1, 0.9, best));
    CHECK_NEAR(best, 0.5, 1e-12);
    const TerrainSample s = c.crest.locate(0.1, 0.9);
    CHECK(s.valid);
    CHECK_NEAR(s.distance, 0.5, 1e-12);
    CHECK_NEAR(s.row, 400.0, 1e-9);
}

// Up to 1.2 m the path leaves the cell's interior (col >= 1), so the walk cannot decide and the
// golden section searches [0.1, 1.2]: 16 steps leave a bracket of 1.1 * 0.618^16 = 5.5e-4. Near the
// crest t = -8 (d - 0.5)^2 to second order, so its row is within 1000 * 8 * (5.5e-4)^2 = 0.003 of 400.
TEST(locate_falls_back_to_golden_section_off_the_interior) {
    CrestFixture c;
    double best = 0.0;
    CHECK(!c.crest.exact_crest(0.1, 1.2, best));
    const TerrainSample s = c.crest.locate(0.1, 1.2);
    CHECK_NEAR(s.distance, 0.5, 5.5e-4);
    CHECK_NEAR(s.row, 400.0, 0.003);
}

// A 2 x 2 grid reads terrain half a cell beyond its outer nodes, up to col = row = 1.5: from a sample
// at 0.9 and none at 2.5, bisection ends within 1.6 / 2^16 = 2.4e-5 before 1.5.
TEST(terrain_end_is_found_by_bisection) {
    CrestFixture c;
    const TerrainSample valid = c.sampler.evaluate(0.9);
    CHECK(valid.valid);
    CHECK(!c.sampler.evaluate(2.5).valid);
    const TerrainSample end = c.crest.terrain_end(valid, 2.5);
    CHECK(end.valid);
    CHECK(end.distance <= 1.5);
    CHECK(end.distance > 1.5 - 2.5e-5);
}

// A sampled crest above the skyline is a candidate; one more than refine_margin_rows (2) below is
// not; one within the margin is, when nothing (no max levels) rules it out.
TEST(a_crest_candidate_is_higher_than_both_neighbours_near_the_skyline) {
    CrestFixture c;
    TerrainSample previous, current, next;
    previous.valid = current.valid = next.valid = true;
    previous.row = 500.0;
    current.row = 300.0;
    next.row = 400.0;
    CHECK(c.crest.is_candidate(previous, current, next, 350.0));
    current.row = 360.0;
    CHECK(!c.crest.is_candidate(previous, current, next, 350.0));
    CHECK(c.crest.is_candidate(previous, current, next, 359.0));
    next.valid = false;
    CHECK(!c.crest.is_candidate(previous, current, next, 359.0));
}
