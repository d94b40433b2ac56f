// The ground seen at each pixel of a render, back on the DEM's map.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "perspective/terrain.hpp"

namespace perspective {

// From DEM node coordinates (col, row) of the window rendered to the DEM's CRS:
//   X = c[0] + col c[1] + row c[2],  Y = c[3] + col c[4] + row c[5]
// (GDAL's geotransform moved to the window's first node, the centre of its first cell).
using NodeTransform = std::array<double, 6>;

// Ground points of an image whose column k looks along azimuth a_k: the pixel
// at map distance d shows the ground at frame point (d sin a_k, d cos a_k),
// since the frame is azimuthal equidistant about the observer (a geodesic from
// the observer is a straight radial line there, and its length is d). Its
// position on the DEM comes from the frame map, and its height is the DEM's
// bilinear height there (terrain.hpp). Pixels with a NaN distance (sky, gaps),
// or whose point lies off the frame map, get NaN in all three outputs.
//
// `distance` is rows x cols, row-major; `sin_az`, `cos_az` hold cols values;
// `x`, `y`, `z` receive rows x cols values each.
void ground_points(const float* distance, int rows, int cols, const double* sin_az, const double* cos_az,
                   const FrameMap& map, const Grid& dem, const NodeTransform& transform, double* x, double* y,
                   double* z);

// The levels of detail a render read, level 0 first (read apart, or the mean levels the core builds
// from one window), whose heights the pixels take as the render's samples took them: the pixel at map distance d reads level k, the last whose start d
// reaches (schedule.hpp's level_start), at node ((col - (2^k - 1) / 2) / 2^k - origin col of k, the
// same of row), col and row its node of level 0 (of the frame the map locates).
struct GroundLevels {
    std::vector<Grid> grids;                     // each level's grid
    std::vector<std::array<double, 2>> origins;  // (col, row) of each grid's first node within its full level
    std::vector<double> starts;                  // distance (m) from which each level is read; starts[0] = 0
};

// ground_points over levels read apart: X and Y as from level 0's nodes, Z from the pixel's level.
void ground_points(const float* distance, int rows, int cols, const double* sin_az, const double* cos_az,
                   const FrameMap& map, const GroundLevels& levels, const NodeTransform& transform, double* x,
                   double* y, double* z);

}  // namespace perspective
