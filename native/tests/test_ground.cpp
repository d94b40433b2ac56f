// ground.hpp: ground_points on a 3 x 3 DEM whose heights are a plane, z = 10 row + col,
// and a frame map that puts the frame point (x, y) at DEM (col, row) = ((x + 10) / 10, (y + 10) / 10).
#include <cmath>
#include <vector>

#include "check.hpp"
#include "perspective/ground.hpp"

using perspective::FrameMap;
using perspective::Grid;
using perspective::ground_points;
using perspective::NodeTransform;

TEST(ground_points_follow_each_column_azimuth_onto_the_dem) {
    const float heights[] = {0, 1, 2, 10, 11, 12, 20, 21, 22};
    const Grid dem{heights, 3, 3};
    const double lattice_col[] = {0.0, 2.0, 0.0, 2.0};
    const double lattice_row[] = {0.0, 0.0, 2.0, 2.0};
    const FrameMap map{lattice_col, lattice_row, 2, 2, -10.0, -10.0, 20.0};
    // X = 1000 + 30 col, Y = 2000 - 30 row.
    const NodeTransform transform = {1000.0, 30.0, 0.0, 2000.0, 0.0, -30.0};
    // 2 rows x 3 columns; columns look east, north and west.
    const double sin_az[] = {1.0, 0.0, -1.0};
    const double cos_az[] = {0.0, 1.0, 0.0};
    const float distance[] = {5.0f, 0.0f, 10.0f, NAN, 50.0f, 2.5f};
    std::vector<double> x(6), y(6), z(6);
    ground_points(distance, 2, 3, sin_az, cos_az, map, dem, transform, x.data(), y.data(), z.data());
    // Row 0, east 5 m: frame (5, 0), DEM (1.5, 1).
    CHECK_NEAR(x[0], 1045.0, 1e-12);
    CHECK_NEAR(y[0], 1970.0, 1e-12);
    CHECK_NEAR(z[0], 11.5, 1e-12);
    // Row 0, distance 0: the observer's own point, DEM (1, 1).
    CHECK_NEAR(x[1], 1030.0, 1e-12);
    CHECK_NEAR(y[1], 1970.0, 1e-12);
    CHECK_NEAR(z[1], 11.0, 1e-12);
    // Row 0, west 10 m: frame (-10, 0), DEM (0, 1), on the lattice's edge.
    CHECK_NEAR(x[2], 1000.0, 1e-12);
    CHECK_NEAR(z[2], 10.0, 1e-12);
    // Row 1: sky (NaN), then north 50 m off the frame map: NaN in all three.
    for (int i : {3, 4}) {
        CHECK(std::isnan(x[i]) && std::isnan(y[i]) && std::isnan(z[i]));
    }
    // Row 1, west 2.5 m: frame (-2.5, 0), DEM (0.75, 1).
    CHECK_NEAR(x[5], 1022.5, 1e-12);
    CHECK_NEAR(y[5], 1970.0, 1e-12);
    CHECK_NEAR(z[5], 10.75, 1e-12);
}

TEST(ground_points_over_levels_take_z_from_the_level_of_each_distance) {
    // Level 0: the plane z = 10 row + col on 3 x 3 nodes; level 1: 2 x 2 nodes of 100, 101 / 110, 111,
    // its first node the full level 1's (0, 0). A level-0 node (col, row) reads level 1 at
    // ((col - 0.5) / 2, (row - 0.5) / 2). Level 1 is read from 6 m on.
    const float heights0[] = {0, 1, 2, 10, 11, 12, 20, 21, 22};
    const float heights1[] = {100, 101, 110, 111};
    perspective::GroundLevels levels{{Grid{heights0, 3, 3}, Grid{heights1, 2, 2}}, {{0.0, 0.0}, {0.0, 0.0}},
                                     {0.0, 6.0}};
    const double lattice_col[] = {0.0, 2.0, 0.0, 2.0};
    const double lattice_row[] = {0.0, 0.0, 2.0, 2.0};
    const FrameMap map{lattice_col, lattice_row, 2, 2, -10.0, -10.0, 20.0};
    const NodeTransform transform = {1000.0, 30.0, 0.0, 2000.0, 0.0, -30.0};
    const double sin_az[] = {1.0, 1.0};
    const double cos_az[] = {0.0, 0.0};
    const float distance[] = {5.0f, 6.0f};  // east: DEM (1.5, 1) and (1.6, 1)
    std::vector<double> x(2), y(2), z(2);
    ground_points(distance, 1, 2, sin_az, cos_az, map, levels, transform, x.data(), y.data(), z.data());
    CHECK_NEAR(z[0], 11.5, 1e-12);  // level 0, as the one-grid overload
    CHECK_NEAR(x[0], 1045.0, 1e-12);
    // Level 1 at ((1.6 - 0.5) / 2, (1 - 0.5) / 2) = (0.55, 0.25): 100 + 0.55 + 10 * 0.25.
    CHECK_NEAR(z[1], 103.05, 1e-12);
    CHECK_NEAR(x[1], 1048.0, 1e-12);  // X and Y from level 0's node, whatever the level
    CHECK_NEAR(y[1], 1970.0, 1e-12);
    // The level's origin shifts its nodes: with (0, -1), row 0.25 + 1 = 1.25 lies past the grid's last
    // row, which the edge rule holds to: 110 + 0.55.
    levels.origins[1] = {0.0, -1.0};
    ground_points(distance, 1, 2, sin_az, cos_az, map, levels, transform, x.data(), y.data(), z.data());
    CHECK_NEAR(z[1], 110.55, 1e-12);
}
