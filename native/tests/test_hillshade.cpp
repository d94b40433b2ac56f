// hillshade.hpp and shade_source.hpp: one node's hillshade, by hand, and the same values as
// hillshade() over the whole grid, nodata and edges included.
#include <cmath>
#include <limits>
#include <vector>

#include "../src/hillshade.hpp"
#include "../src/shade_source.hpp"
#include "check.hpp"

using perspective::Grid;
using perspective::HillshadeOptions;
using perspective::Pyramid;
using perspective::internal::HillshadeModel;
using perspective::internal::Scene;
using perspective::internal::ShadeSource;

namespace {

constexpr double pi = 3.14159265358979323846;

// z = 3 col (10 m cells, north up): dz/dx = 0.3, dz/dy = 0. Light from the west (azimuth 270 deg)
// at 45 deg: l = (-cos 45, 0, sin 45), n = (-0.3, 0, 1) / sqrt(1.09), so
// shade = 255 (0.3 cos 45 + sin 45) / sqrt(1.09) = 255 * 0.8805 = 224.53.
HillshadeOptions west_light() {
    HillshadeOptions options;
    options.light_azimuth = 270.0 * pi / 180.0;
    options.light_altitude = 45.0 * pi / 180.0;
    options.dx_dcol = 10.0;
    options.dy_drow = -10.0;
    return options;
}

}  // namespace

TEST(hillshade_model_of_a_plane_rising_east_lit_from_the_west) {
    std::vector<float> z(25);
    for (int i = 0; i < 5; ++i) {
        for (int j = 0; j < 5; ++j) z[i * 5 + j] = static_cast<float>(3 * j);
    }
    const Grid grid{z.data(), 5, 5};
    const HillshadeModel model(west_light());
    const double expected = 255.0 * (0.3 * std::cos(pi / 4) + std::sin(pi / 4)) / std::sqrt(1.09);
    CHECK_NEAR(model.at(grid, 2, 2), expected, 1e-4);
    CHECK_NEAR(expected, 224.53, 0.01);
    // At the west edge the neighbour off the grid takes the centre's height: half the slope.
    const double edge = 255.0 * (0.15 * std::cos(pi / 4) + std::sin(pi / 4)) / std::sqrt(1.0225);
    CHECK_NEAR(model.at(grid, 2, 0), edge, 1e-4);
}

// A 7 x 9 grid of hills with nodata in it and at an edge: every node of the model is the value
// hillshade() writes there, bit for bit, and the shade source's reads are the bilinear reads of
// that hillshade.
TEST(hillshade_model_and_shade_source_give_hillshades_values) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const int rows = 7, cols = 9;
    std::vector<float> z(rows * cols);
    for (int i = 0; i < rows; ++i) {
        for (int j = 0; j < cols; ++j) z[i * cols + j] = static_cast<float>(20.0 * std::sin(0.7 * j) * std::cos(0.5 * i));
    }
    z[3 * cols + 4] = nan;
    z[0 * cols + 8] = nan;
    const Grid grid{z.data(), rows, cols};
    HillshadeOptions options = west_light();
    options.light_azimuth = 1.1;
    options.dx_drow = 2.0;
    std::vector<float> whole(rows * cols);
    perspective::hillshade(grid, whole.data(), options);
    const HillshadeModel model(options);
    for (int i = 0; i < rows; ++i) {
        for (int j = 0; j < cols; ++j) {
            const float a = model.at(grid, i, j), b = whole[i * cols + j];
            CHECK((std::isnan(a) && std::isnan(b)) || a == b);
        }
    }
    const Pyramid dem(std::vector<Grid>{grid}, {0}, {0});
    const Grid shade_grid{whole.data(), rows, cols};
    const Pyramid shade(std::vector<Grid>{shade_grid}, {0}, {0});
    Scene computed, given;
    computed.dem = given.dem = &dem;
    computed.shade_models = &model;
    given.shade = &shade;
    const ShadeSource from_model(computed), from_levels(given);
    for (double col = -0.5; col <= cols - 0.5; col += 0.37) {
        for (double row = -0.5; row <= rows - 0.5; row += 0.41) {
            const double a = from_model.read(0, col, row), b = from_levels.read(0, col, row);
            CHECK((std::isnan(a) && std::isnan(b)) || a == b);
        }
    }
    CHECK(from_model.cell(0, 1, 1, 0.25, 0.75) == perspective::bilinear_cell(whole.data() + cols + 1, cols, 0.25, 0.75));
}
