// A column's path over a small DEM for the renderer's step tests: a 2 x 2 frame map with a 10 m
// step whose DEM position is linear in the frame's x (col = col0 + col_per_x x, row = row0 +
// row_per_x x, whatever y), so that the column due east (azimuth 90 degrees) runs at
//   col(d) = col0 + col_per_x d,  row(d) = row0 + row_per_x d.
// The camera's pixel subtends 0.001 rad (36 mm film of 1000 columns at 36 mm), the image is 800 rows
// (H/2 = 400); the reach is 10 m (one lattice segment), the cell 1 m.
#pragma once

#include <cmath>
#include <vector>

#include "../src/bounds.hpp"
#include "../src/cell_walk.hpp"
#include "../src/column_path.hpp"
#include "../src/projection.hpp"
#include "../src/sampler.hpp"
#include "../src/scene.hpp"
#include "../src/schedule.hpp"

struct PathFixture {
    PathFixture(std::vector<float> heights, int rows, int cols, double col0, double col_per_x, double row0,
                double row_per_x, double eye, double drop_factor = 0.0)
        : z(std::move(heights)),
          grid{z.data(), rows, cols},
          dem(grid, perspective::Reduce::Mean, 1),
          map_col{col0, col0 + 10.0 * col_per_x, col0, col0 + 10.0 * col_per_x},
          map_row{row0, row0 + 10.0 * row_per_x, row0, row0 + 10.0 * row_per_x},
          map{map_col.data(), map_row.data(), 2, 2, 0.0, 0.0, 10.0},
          camera(make_camera()),
          options(make_options(drop_factor)),
          schedule(options, camera, map, 1),
          scene(make_scene(eye)),
          extent(scene),
          walk(scene, path, extent) {
        path.resize(schedule.knots);
        path.place(map, schedule, 1.0, 0.0);  // due east: sin 1, cos 0
        projection.half_height = 400.0;
        projection.scale = 1000.0;
        projection.eye = eye;
        projection.drop_factor = schedule.drop_factor;
        bound.rows.assign(schedule.segments, -std::numeric_limits<double>::infinity());
    }

    static perspective::Camera make_camera() {
        perspective::Camera c;
        c.focal_length_mm = 36.0;
        c.film_width_mm = 36.0;
        c.image_width = 1000;
        c.image_height = 800;
        c.azimuth = 0.5 * 3.14159265358979323846;
        return c;
    }

    // Curvature with refraction 0 and R = 1 / (2 drop_factor): the drop is drop_factor d^2.
    static perspective::Options make_options(double drop_factor) {
        perspective::Options o;
        o.reach = 10.0;
        o.cell_size = 1.0;
        o.curvature = drop_factor > 0.0;
        o.refraction = 0.0;
        o.earth_radius = drop_factor > 0.0 ? 1.0 / (2.0 * drop_factor) : 6371008.8;
        return o;
    }

    perspective::internal::Scene make_scene(double eye) const {
        perspective::internal::Scene s;
        s.dem = &dem;
        s.map = &map;
        s.camera = &camera;
        s.options = &options;
        s.schedule = &schedule;
        s.eye = eye;
        s.frame_cols = grid.cols;
        s.frame_rows = grid.rows;
        return s;
    }

    std::vector<float> z;
    perspective::Grid grid;
    perspective::Pyramid dem;
    std::vector<double> map_col;
    std::vector<double> map_row;
    perspective::FrameMap map;
    perspective::Camera camera;
    perspective::Options options;
    perspective::internal::DistanceSchedule schedule;
    perspective::internal::Scene scene;
    perspective::internal::LevelExtent extent;
    perspective::internal::ColumnPath path;
    perspective::internal::ColumnProjection projection;
    perspective::internal::ColumnBound bound;
    perspective::internal::CellWalk walk;
};
