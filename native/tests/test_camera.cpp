// camera.hpp: the column geometry, the collinearity equations (project) and the
// earth's drop, on a camera small enough to compute by hand: f = 10 mm on a film
// 20 mm wide, 2 x 2 pixels of 10 mm, so column 0's centre is at x = -5 mm.
#include <cmath>

#include "check.hpp"
#include "perspective/camera.hpp"

using perspective::Camera;
using perspective::earth_drop;
using perspective::ImagePoint;
using perspective::Projection;
using perspective::project;

namespace {

const double kPi = 3.14159265358979323846;

Camera small_camera(Projection projection, double azimuth = 0.0) {
    Camera camera;
    camera.focal_length_mm = 10.0;
    camera.film_width_mm = 20.0;
    camera.image_width = 2;
    camera.image_height = 2;
    camera.azimuth = azimuth;
    camera.projection = projection;
    return camera;
}

}  // namespace

TEST(planar_columns_angle_row_scale_and_reach) {
    const Camera camera = small_camera(Projection::Planar);
    CHECK_NEAR(camera.pixel_mm(), 10.0, 0.0);
    CHECK_NEAR(camera.column_film_x(0), -5.0, 0.0);
    CHECK_NEAR(camera.column_film_x(1), 5.0, 0.0);
    CHECK_NEAR(camera.column_angle(0), -std::atan(0.5), 1e-15);  // tan(theta) = x / f
    CHECK_NEAR(camera.column_angle(1), std::atan(0.5), 1e-15);
    // f / (p cos theta) = 1 / cos(atan 0.5) = sqrt(1.25)
    CHECK_NEAR(camera.row_scale(0), std::sqrt(1.25), 1e-15);
    // sqrt(f^2 + x^2) / p = sqrt(125) / 10
    CHECK_NEAR(camera.column_reach(1), std::sqrt(1.25), 1e-15);
}

TEST(planar_columns_of_the_default_camera) {
    const Camera camera;  // 34 mm on 36 mm, 1200 px: p = 0.03 mm
    CHECK_NEAR(camera.pixel_mm(), 0.03, 1e-17);
    CHECK_NEAR(camera.column_film_x(0), -17.985, 1e-12);
    CHECK_NEAR(camera.row_scale(600), 34.0 / 0.03 / std::cos(std::atan(0.015 / 34.0)), 1e-9);
    CHECK_NEAR(camera.column_reach(0), std::hypot(34.0, 17.985) / 0.03, 1e-9);
}

TEST(cylindrical_columns_angle_row_scale_and_reach) {
    const Camera camera = small_camera(Projection::Cylindrical);
    CHECK_NEAR(camera.column_angle(0), -0.5, 1e-15);  // theta = x / f
    CHECK_NEAR(camera.column_angle(1), 0.5, 1e-15);
    CHECK_NEAR(camera.row_scale(0), 1.0, 0.0);        // f / p in every column
    CHECK_NEAR(camera.column_reach(1), 1.0, 0.0);
}

TEST(project_planar_looking_north) {
    const Camera camera = small_camera(Projection::Planar);
    // dx = 5, dy = 10, dz = 2: u = 10, v = 5; x = f v / u = 5 mm, y = f dz / u = 2 mm.
    const ImagePoint p = project(camera, 5.0, 10.0, 2.0);
    CHECK_NEAR(p.depth, 10.0, 1e-15);
    CHECK_NEAR(p.col, 1.5, 1e-15);   // W/2 + x / p
    CHECK_NEAR(p.row, 0.8, 1e-15);   // H/2 - y / p
}

TEST(project_planar_looking_east) {
    const Camera camera = small_camera(Projection::Planar, kPi / 2);
    // u = dx = 5, v = -dy = -10: x = -20 mm, y = 4 mm.
    const ImagePoint p = project(camera, 5.0, 10.0, 2.0);
    CHECK_NEAR(p.depth, 5.0, 1e-14);
    CHECK_NEAR(p.col, -1.0, 1e-14);
    CHECK_NEAR(p.row, 0.6, 1e-14);
    CHECK(project(camera, -1.0, 0.0, 0.0).depth < 0.0);  // behind the camera
}

TEST(project_cylindrical) {
    const Camera camera = small_camera(Projection::Cylindrical);
    // 45 degrees right of the axis: x = f pi / 4; level: y = 0.
    const ImagePoint right = project(camera, 10.0, 10.0, 0.0);
    CHECK_NEAR(right.col, 1.0 + kPi / 4.0, 1e-14);
    CHECK_NEAR(right.row, 1.0, 0.0);
    // Straight ahead, 10 m up at 10 m: y = f dz / d = 10 mm, one pixel.
    const ImagePoint up = project(camera, 0.0, 10.0, 10.0);
    CHECK_NEAR(up.col, 1.0, 0.0);
    CHECK_NEAR(up.row, 0.0, 1e-15);
    // Behind the eye, still on the film of a panorama: 180 degrees off the axis.
    CHECK_NEAR(project(camera, 1e-300, -10.0, 0.0).col, 1.0 + kPi, 1e-14);
}

TEST(project_agrees_with_the_column_geometry) {
    // A point at map distance d along a column's azimuth lands on its centre,
    // at row H/2 - row_scale * dz / d.
    for (Projection projection : {Projection::Planar, Projection::Cylindrical}) {
        const Camera camera = small_camera(projection, 0.3);
        for (int column = 0; column < 2; ++column) {
            const double azimuth = camera.azimuth + camera.column_angle(column);
            const double d = 250.0, dz = 7.0;
            const ImagePoint p = project(camera, d * std::sin(azimuth), d * std::cos(azimuth), dz);
            CHECK_NEAR(p.col, column + 0.5, 1e-12);
            CHECK_NEAR(p.row, 1.0 - camera.row_scale(column) * dz / d, 1e-12);
        }
    }
}

TEST(earth_drop_is_one_minus_k_d_squared_over_2r) {
    CHECK_NEAR(earth_drop(1000.0, 0.0, 500000.0), 1.0, 1e-15);     // 1e6 / 1e6
    CHECK_NEAR(earth_drop(1000.0, 0.5, 500000.0), 0.5, 1e-15);
    CHECK_NEAR(earth_drop(10000.0, 0.13, 6371000.0), 0.87e8 / 12742000.0, 1e-12);  // 6.8278 m
    CHECK_NEAR(earth_drop(0.0, 0.13, 6371000.0), 0.0, 0.0);
}
