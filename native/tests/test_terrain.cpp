// terrain.hpp: the bilinear reads, FrameMap::locate and the Pyramid's levels, on
// grids small enough to compute each expected value by hand.
#include <cmath>
#include <limits>
#include <vector>

#include "check.hpp"
#include "perspective/terrain.hpp"

using perspective::bilinear;
using perspective::bilinear_cell;
using perspective::bilinear_edge;
using perspective::bilinear_inside;
using perspective::FrameMap;
using perspective::Grid;
using perspective::Pyramid;
using perspective::Reduce;

namespace {

// 2 x 2 nodes: z00 = 0, z01 = 1 (row 0), z10 = 2, z11 = 7 (row 1).
const float kCell[] = {0.0f, 1.0f, 2.0f, 7.0f};

Grid cell_grid() { return Grid{kCell, 2, 2}; }

}  // namespace

// z = (1-a)(1-b) z00 + a(1-b) z01 + (1-a) b z10 + a b z11
TEST(bilinear_reads_the_nodes_and_the_formula_between_them) {
    const Grid g = cell_grid();
    CHECK_NEAR(bilinear(g, 0.0, 0.0), 0.0, 0.0);
    CHECK_NEAR(bilinear(g, 1.0, 0.0), 1.0, 0.0);
    CHECK_NEAR(bilinear(g, 0.0, 1.0), 2.0, 0.0);
    CHECK_NEAR(bilinear(g, 1.0, 1.0), 7.0, 0.0);
    CHECK_NEAR(bilinear(g, 0.5, 0.5), 2.5, 1e-15);            // (0 + 1 + 2 + 7) / 4
    CHECK_NEAR(bilinear(g, 0.5, 0.0), 0.5, 1e-15);            // along the top edge
    // a = 0.25, b = 0.75: 0.1875 * 0 + 0.0625 * 1 + 0.5625 * 2 + 0.1875 * 7 = 2.5
    CHECK_NEAR(bilinear(g, 0.25, 0.75), 2.5, 1e-15);
    // a = 0.8, b = 0.1: 0.18 * 0 + 0.72 * 1 + 0.02 * 2 + 0.08 * 7 = 1.32
    CHECK_NEAR(bilinear(g, 0.8, 0.1), 1.32, 1e-15);
}

TEST(bilinear_cell_inside_and_edge_agree_in_the_interior) {
    const Grid g = cell_grid();
    for (double a : {0.0, 0.3, 0.999}) {
        for (double b : {0.0, 0.6, 0.999}) {
            const double expected = (1 - a) * (1 - b) * 0 + a * (1 - b) * 1 + (1 - a) * b * 2 + a * b * 7;
            CHECK_NEAR(bilinear_cell(kCell, 2, a, b), expected, 1e-14);
            CHECK_NEAR(bilinear_inside(g, a, b), expected, 1e-14);
            CHECK_NEAR(bilinear_edge(g, a, b), expected, 1e-14);
        }
    }
}

TEST(bilinear_edge_reads_half_a_cell_out_and_nothing_beyond) {
    const Grid g = cell_grid();
    // Within half a cell outside the outer nodes the edge value holds (clamped onto the edge).
    CHECK_NEAR(bilinear(g, -0.5, 0.5), 1.0, 1e-15);   // column 0 at row 0.5: (0 + 2) / 2
    CHECK_NEAR(bilinear(g, 1.5, 0.0), 1.0, 0.0);      // node (0, 1)
    CHECK_NEAR(bilinear(g, 1.0, 1.5), 7.0, 0.0);      // node (1, 1)
    CHECK_NEAR(bilinear(g, -0.5, -0.5), 0.0, 0.0);    // corner
    // Beyond that: no terrain.
    CHECK(std::isnan(bilinear(g, -0.51, 0.5)));
    CHECK(std::isnan(bilinear(g, 0.5, 1.51)));
    CHECK(std::isnan(bilinear(g, NAN, 0.5)));
}

TEST(bilinear_is_nodata_when_a_node_of_its_cell_is) {
    const float values[] = {0.0f, 1.0f, 2.0f, std::numeric_limits<float>::quiet_NaN(), 4.0f, 5.0f};
    const Grid g{values, 2, 3};  // row 0: 0 1 2; row 1: NaN 4 5
    CHECK_NEAR(bilinear(g, 1.5, 0.5), (1.0 + 2.0 + 4.0 + 5.0) / 4.0, 1e-15);  // a cell without NaN
    CHECK_NEAR(bilinear(g, 2.0, 0.0), 2.0, 0.0);                             // its far corner
    CHECK(std::isnan(bilinear(g, 0.5, 0.5)));
    CHECK(std::isnan(bilinear(g, 0.0, 1.0)));  // the NaN node itself
    CHECK(std::isnan(bilinear(g, 0.0, 0.0)));  // a weight of 0 does not hide a NaN node of the cell
}

TEST(bilinear_on_one_cell_reads_its_value_everywhere_on_it) {
    const float value[] = {42.0f};
    const Grid g{value, 1, 1};
    CHECK_NEAR(bilinear(g, 0.0, 0.0), 42.0, 0.0);
    CHECK_NEAR(bilinear(g, 0.5, -0.5), 42.0, 0.0);
    CHECK(std::isnan(bilinear(g, 0.6, 0.0)));
}

// A 2 x 2 lattice over x, y in [-100, 100] m: col = (x + 100) / 20, row = (100 - y) / 10 (north up).
namespace {
const double kLatticeCol[] = {0.0, 10.0, 0.0, 10.0};
const double kLatticeRow[] = {20.0, 20.0, 0.0, 0.0};  // lattice row 0 is y = -100
FrameMap square_map() { return FrameMap{kLatticeCol, kLatticeRow, 2, 2, -100.0, -100.0, 200.0}; }
}  // namespace

TEST(frame_map_locates_points_by_bilinear_lattice_weights) {
    const FrameMap map = square_map();
    double col = -1.0, row = -1.0;
    CHECK(map.locate(0.0, 0.0, col, row));
    CHECK_NEAR(col, 5.0, 1e-12);
    CHECK_NEAR(row, 10.0, 1e-12);
    CHECK(map.locate(-100.0, -100.0, col, row));
    CHECK_NEAR(col, 0.0, 0.0);
    CHECK_NEAR(row, 20.0, 0.0);
    CHECK(map.locate(100.0, 100.0, col, row));  // the lattice's far corner is inside
    CHECK_NEAR(col, 10.0, 1e-12);
    CHECK_NEAR(row, 0.0, 1e-12);
    CHECK(map.locate(50.0, -60.0, col, row));
    CHECK_NEAR(col, 7.5, 1e-12);
    CHECK_NEAR(row, 16.0, 1e-12);
}

TEST(frame_map_refuses_points_off_the_lattice) {
    const FrameMap map = square_map();
    double col = 0.0, row = 0.0;
    CHECK(!map.locate(100.001, 0.0, col, row));
    CHECK(!map.locate(0.0, -100.001, col, row));
    CHECK(!map.locate(NAN, 0.0, col, row));
}

TEST(frame_map_between_lattice_points_is_bilinear_not_affine) {
    // One corner bent: col at (x, y) = (100, 100) is 30 instead of 10.
    const double col_values[] = {0.0, 10.0, 0.0, 30.0};
    const FrameMap map{col_values, kLatticeRow, 2, 2, -100.0, -100.0, 200.0};
    double col = 0.0, row = 0.0;
    CHECK(map.locate(0.0, 0.0, col, row));
    CHECK_NEAR(col, (0.0 + 10.0 + 0.0 + 30.0) / 4.0, 1e-12);
    CHECK(map.locate(100.0, 0.0, col, row));  // a = 1, b = 0.5: (10 + 30) / 2
    CHECK_NEAR(col, 20.0, 1e-12);
}

TEST(frame_map_is_false_where_the_lattice_is_not_finite) {
    const double col_values[] = {0.0, 10.0, 0.0, NAN};
    const FrameMap map{col_values, kLatticeRow, 2, 2, -100.0, -100.0, 200.0};
    double col = 0.0, row = 0.0;
    CHECK(!map.locate(0.0, 0.0, col, row));
}

namespace {
// rows x cols nodes valued cols i + j.
std::vector<float> ramp(int rows, int cols) {
    std::vector<float> v(static_cast<std::size_t>(rows) * cols);
    for (int i = 0; i < rows; ++i)
        for (int j = 0; j < cols; ++j) v[static_cast<std::size_t>(i) * cols + j] = static_cast<float>(cols * i + j);
    return v;
}
}  // namespace

TEST(pyramid_mean_and_max_levels_of_a_4_by_4_grid) {
    const std::vector<float> values = ramp(4, 4);
    const Grid base{values.data(), 4, 4};
    const Pyramid mean(base, Reduce::Mean, 8);
    CHECK(mean.levels() == 2);  // 4 x 4, then 2 x 2; a 2 x 2 level is not halved again
    CHECK(mean.level(0).data == values.data());  // level 0 is the base itself
    const Grid& m = mean.level(1);
    CHECK(m.rows == 2 && m.cols == 2);
    CHECK_NEAR(m.at(0, 0), (0 + 1 + 4 + 5) / 4.0, 0.0);
    CHECK_NEAR(m.at(0, 1), (2 + 3 + 6 + 7) / 4.0, 0.0);
    CHECK_NEAR(m.at(1, 0), (8 + 9 + 12 + 13) / 4.0, 0.0);
    CHECK_NEAR(m.at(1, 1), (10 + 11 + 14 + 15) / 4.0, 0.0);
    const Pyramid highest(base, Reduce::Max, 8);
    const Grid& h = highest.level(1);
    CHECK_NEAR(h.at(0, 0), 5.0, 0.0);
    CHECK_NEAR(h.at(0, 1), 7.0, 0.0);
    CHECK_NEAR(h.at(1, 0), 13.0, 0.0);
    CHECK_NEAR(h.at(1, 1), 15.0, 0.0);
}

TEST(pyramid_repeats_the_last_row_and_column_of_an_odd_grid) {
    const std::vector<float> values = ramp(5, 5);  // 5 i + j
    const Pyramid mean(Grid{values.data(), 5, 5}, Reduce::Mean, 8);
    CHECK(mean.levels() == 2);  // 5 x 5, then 3 x 3
    const Grid& m = mean.level(1);
    CHECK(m.rows == 3 && m.cols == 3);
    CHECK_NEAR(m.at(0, 0), (0 + 1 + 5 + 6) / 4.0, 0.0);
    CHECK_NEAR(m.at(0, 2), (4 + 4 + 9 + 9) / 4.0, 0.0);      // last column repeated
    CHECK_NEAR(m.at(2, 0), (20 + 21 + 20 + 21) / 4.0, 0.0);  // last row repeated
    CHECK_NEAR(m.at(2, 2), 24.0, 0.0);
}

TEST(pyramid_levels_of_8_by_8_and_the_level_limit) {
    const std::vector<float> values = ramp(8, 8);
    const Grid base{values.data(), 8, 8};
    const Pyramid all(base, Reduce::Max, 10);
    CHECK(all.levels() == 3);  // 8, 4, 2
    CHECK(all.level(2).rows == 2 && all.level(2).cols == 2);
    CHECK_NEAR(all.level(2).at(0, 0), 27.0, 0.0);  // the highest of the top-left 4 x 4 block: 8 * 3 + 3
    CHECK_NEAR(all.level(2).at(1, 1), 63.0, 0.0);
    CHECK(Pyramid(base, Reduce::Max, 2).levels() == 2);
    CHECK(Pyramid(base, Reduce::Max, 1).levels() == 1);
}

TEST(pyramid_mean_keeps_nodata_and_max_skips_it) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<float> values = ramp(4, 4);
    values[0] = nan;                             // in the top-left block
    values[2] = values[3] = values[6] = values[7] = nan;  // the whole top-right block
    const Grid base{values.data(), 4, 4};
    const Pyramid mean(base, Reduce::Mean, 8);
    CHECK(std::isnan(mean.level(1).at(0, 0)));
    CHECK(std::isnan(mean.level(1).at(0, 1)));
    CHECK_NEAR(mean.level(1).at(1, 0), 10.5, 0.0);
    const Pyramid highest(base, Reduce::Max, 8);
    CHECK_NEAR(highest.level(1).at(0, 0), 5.0, 0.0);
    CHECK(highest.level(1).at(0, 1) == -std::numeric_limits<float>::infinity());
}

// Max levels with nodata counted as a height (99): the 4 x 4 ramp 4 i + j with node (0, 0) and the
// top-right block nodata. Level 1: max(99, 1, 4, 5) = 99, the nodata block 99, the bottom blocks
// 13 and 15 as they are; level 0 is the grid itself, nodata kept. An 8 x 8 ramp with one nodata
// node builds as many levels as without, the top one 99.
TEST(pyramid_max_counts_nodata_as_the_height_given) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<float> values = ramp(4, 4);
    values[0] = nan;
    values[2] = values[3] = values[6] = values[7] = nan;
    const Grid base{values.data(), 4, 4};
    const Pyramid filled(base, 99.0f, 8);
    CHECK(filled.levels() == 2);
    CHECK(std::isnan(filled.level(0).at(0, 0)));
    CHECK_NEAR(filled.level(1).at(0, 0), 99.0, 0.0);
    CHECK_NEAR(filled.level(1).at(0, 1), 99.0, 0.0);
    CHECK_NEAR(filled.level(1).at(1, 0), 13.0, 0.0);
    CHECK_NEAR(filled.level(1).at(1, 1), 15.0, 0.0);
    std::vector<float> larger = ramp(8, 8);
    larger[9] = nan;
    const Pyramid eight(Grid{larger.data(), 8, 8}, 99.0f, 8);
    CHECK(eight.levels() == Pyramid(Grid{larger.data(), 8, 8}, Reduce::Max, 8).levels());
    CHECK_NEAR(eight.level(eight.levels() - 1).at(0, 0), 99.0, 0.0);
    CHECK(Pyramid(base, 99.0f, 1).levels() == 1);
    // An infinite height is a height (the sampler reads it so), not nodata: its block's top is +inf.
    values[10] = std::numeric_limits<float>::infinity();
    CHECK(Pyramid(base, 99.0f, 8).level(1).at(1, 1) == std::numeric_limits<float>::infinity());
}
