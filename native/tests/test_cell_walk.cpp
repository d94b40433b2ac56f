// cell_walk.hpp: the exact walk's pieces and the coefficients of q(u) = f0 + f1 u + f2 u^2 on them,
// on DEMs small enough to write q by hand (path_fixture.hpp: the column runs at col(d), row(d)).
#include <cmath>
#include <limits>
#include <vector>

#include "check.hpp"
#include "path_fixture.hpp"

using perspective::internal::ScheduleStep;
using perspective::internal::Surface;

namespace {

struct Piece {
    double da, w, f0, f1, f2;
};

// Walks from distance a to b, recording every piece.
Surface walk(const PathFixture& f, double a, double b, std::vector<Piece>& pieces) {
    const ScheduleStep start = f.schedule.step(a), end = f.schedule.step(b);
    return f.walk.walk_path(start, end, [&](double da, double w, double f0, double f1, double f2) {
        pieces.push_back({da, w, f0, f1, f2});
        return true;
    });
}

}  // namespace

// The plane z = 4 col + 2 row (rows 0, 4, 8, 12 and 2, 6, 10, 14), walked along row 0.5 from col 0.25:
// col(d) = 0.25 + d, so z = 4 (0.25 + d) + 1 = 2 + 4d. From d = 0 to 2 the path crosses the column lines
// 1 (d = 0.75) and 2 (d = 1.75): pieces [0, 0.75], [0.75, 1.75], [1.75, 2]. With the eye at 0 and no
// curvature, q = z: f0 = 2 + 4 da, f1 = 4, f2 = 0 (a plane has no twist, x = z00 - z01 - z10 + z11 = 0).
TEST(cell_walk_cuts_the_path_at_cell_lines_and_reads_a_plane_exactly) {
    const PathFixture f({0, 4, 8, 12, 2, 6, 10, 14}, 2, 4, 0.25, 1.0, 0.5, 0.0, 0.0);
    std::vector<Piece> pieces;
    CHECK(walk(f, 0.0, 2.0, pieces) == Surface::Below);
    CHECK(pieces.size() == 3);
    if (pieces.size() != 3) return;
    const double starts[] = {0.0, 0.75, 1.75}, widths[] = {0.75, 1.0, 0.25};
    for (int k = 0; k < 3; ++k) {
        CHECK_NEAR(pieces[k].da, starts[k], 1e-12);
        CHECK_NEAR(pieces[k].w, widths[k], 1e-12);
        CHECK_NEAR(pieces[k].f0, 2.0 + 4.0 * starts[k], 1e-12);
        CHECK_NEAR(pieces[k].f1, 4.0, 1e-12);
        CHECK_NEAR(pieces[k].f2, 0.0, 1e-12);
    }
    // Three pieces: |floor(2.25) - floor(0.25)| + |floor(0.5) - floor(0.5)| + 0 knots + 1.
    CHECK_NEAR(f.walk.pieces_between(f.schedule.step(0.0), f.schedule.step(2.0), 0.25, 0.5, 2.25, 0.5), 3.0, 0.0);
}

// The cell z00 = 0, z01 = 1, z10 = 2, z11 = 7 (twist x = 0 - 1 - 2 + 7 = 4) on the diagonal
// col = row = 0.25 + d: z = a + 2b + 4ab with a = b = 0.25 + u, so
//   z(u) = 0.75 + 3u + 4 (0.0625 + 0.5u + u^2) = 1 + 5u + 4u^2.
// Eye at 0.5 and drop c d^2 with c = 0.001: f0 = 1 - 0.5 = 0.5, f1 = 5, f2 = 4 - 0.001 = 3.999.
TEST(cell_walk_gives_the_quadratic_of_a_twisted_cell_less_eye_and_drop) {
    const PathFixture f({0, 1, 2, 7}, 2, 2, 0.25, 1.0, 0.25, 1.0, 0.5, 0.001);
    std::vector<Piece> pieces;
    CHECK(walk(f, 0.0, 0.5, pieces) == Surface::Below);
    CHECK(pieces.size() == 1);
    if (pieces.size() != 1) return;
    CHECK_NEAR(pieces[0].da, 0.0, 0.0);
    CHECK_NEAR(pieces[0].w, 0.5, 1e-12);
    CHECK_NEAR(pieces[0].f0, 0.5, 1e-12);
    CHECK_NEAR(pieces[0].f1, 5.0, 1e-12);
    CHECK_NEAR(pieces[0].f2, 3.999, 1e-12);
}

// From d = 0.2 on the same cell: a = b = 0.45, z = 0.45 + 0.9 + 4 * 0.2025 = 2.16; f0 = 2.16 - 0.5 - 0.001 *
// 0.04 = 1.65996; f1 = 1 + 2 + (0.45 + 0.45) 4 - 2 * 0.001 * 0.2 = 6.5996.
TEST(cell_walk_starts_a_piece_inside_a_cell) {
    const PathFixture f({0, 1, 2, 7}, 2, 2, 0.25, 1.0, 0.25, 1.0, 0.5, 0.001);
    std::vector<Piece> pieces;
    CHECK(walk(f, 0.2, 0.5, pieces) == Surface::Below);
    CHECK(pieces.size() == 1);
    if (pieces.size() != 1) return;
    CHECK_NEAR(pieces[0].da, 0.2, 1e-15);
    CHECK_NEAR(pieces[0].w, 0.3, 1e-12);
    CHECK_NEAR(pieces[0].f0, 1.65996, 1e-12);
    CHECK_NEAR(pieces[0].f1, 6.5996, 1e-12);
}

// A piece that answers false stops the walk: Above. Nodata in the cell, or a path that leaves the
// level's interior (col 1 and beyond on a 2 x 2 grid), cannot be walked: Unknown.
TEST(cell_walk_stops_above_and_cannot_walk_nodata_or_the_edge) {
    const PathFixture f({0, 1, 2, 7}, 2, 2, 0.25, 1.0, 0.25, 1.0, 0.5);
    const auto above = [](double, double, double, double, double) { return false; };
    CHECK(f.walk.walk_path(f.schedule.step(0.0), f.schedule.step(0.5), above) == Surface::Above);
    std::vector<Piece> pieces;
    CHECK(walk(f, 0.5, 1.0, pieces) == Surface::Unknown);  // the piece [0.75, 1] lies at col >= 1
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const PathFixture holed({0, 1, 2, nan}, 2, 2, 0.25, 1.0, 0.25, 1.0, 0.5);
    pieces.clear();
    CHECK(walk(holed, 0.0, 0.5, pieces) == Surface::Unknown);
    CHECK(pieces.empty());
}
