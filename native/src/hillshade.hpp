// One node's hillshade (hillshade.cpp's formula): Horn's 3 x 3 gradient in the grid's cell vectors
// and Lambert's law. hillshade() computes every node with it; where the levels are read apart, the
// samples compute the nodes they need with it instead (shade_source.hpp), the same values bit for bit.
#pragma once

#include <algorithm>
#include <cmath>

#include "perspective/render.hpp"

namespace perspective::internal {

struct HillshadeModel {
    // (dz/dx, dz/dy) = J^-T (dz/dcol, dz/drow) with J^-T = [a b; c d], and the light's direction.
    double a = 0.0, b = 0.0, c = 0.0, d = 0.0;
    double lx = 0.0, ly = 0.0, lz = 1.0;

    // det J of the cell vectors: a model needs it finite and non-zero (the vectors not parallel).
    static double determinant(const HillshadeOptions& options) {
        return options.dx_dcol * options.dy_drow - options.dx_drow * options.dy_dcol;
    }

    HillshadeModel() = default;
    // The caller has checked determinant(options).
    explicit HillshadeModel(const HillshadeOptions& options) {
        const double det = determinant(options);
        a = options.dy_drow / det;
        b = -options.dy_dcol / det;
        c = -options.dx_drow / det;
        d = options.dx_dcol / det;
        lx = std::sin(options.light_azimuth) * std::cos(options.light_altitude);
        ly = std::cos(options.light_azimuth) * std::cos(options.light_altitude);
        lz = std::sin(options.light_altitude);
    }

    // Lambert's shade from the gradient along the grid, per unit of node spacing.
    float shade(double dz_dcol, double dz_drow) const {
        const double zx = a * dz_dcol + b * dz_drow;
        const double zy = c * dz_dcol + d * dz_drow;
        const double lambert = (-zx * lx - zy * ly + lz) / std::sqrt(zx * zx + zy * zy + 1.0);
        return static_cast<float>(255.0 * std::max(0.0, lambert));
    }

    // Horn's weights over a node's 3 x 3 neighbourhood (north-west to south-east), then `shade`.
    float horn(double nw, double n, double ne, double w, double e, double sw, double s, double se) const {
        return shade(((ne + 2 * e + se) - (nw + 2 * w + sw)) / 8.0, ((sw + 2 * s + se) - (nw + 2 * n + ne)) / 8.0);
    }

    // Node (i, j) of `dem` anywhere: NaN where it is nodata; a neighbour off the grid or without data
    // takes the centre's height.
    float at(const Grid& dem, int i, int j) const {
        const float centre = dem.at(i, j);
        if (std::isnan(centre)) return NAN;
        const auto z = [&](int di, int dj) {
            const int ii = std::clamp(i + di, 0, dem.rows - 1);
            const int jj = std::clamp(j + dj, 0, dem.cols - 1);
            const float v = dem.at(ii, jj);
            return std::isnan(v) ? static_cast<double>(centre) : static_cast<double>(v);
        };
        return horn(z(-1, -1), z(-1, 0), z(-1, 1), z(0, -1), z(0, 1), z(1, -1), z(1, 0), z(1, 1));
    }
};

}  // namespace perspective::internal
