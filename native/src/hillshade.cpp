// The hillshade of a DEM grid: Horn's 3 x 3 gradient (Horn 1981, "Hill shading and the reflectance
// map", Proc. IEEE 69(1)) turned into the frame's metres by the grid's cell vectors J = d(x, y)/d(col, row),
//   (dz/dx, dz/dy) = J^-T (dz/dcol, dz/drow),
// and Lambert's law: shade = 255 max(0, n . l), n = (-dz/dx, -dz/dy, 1) / |.|,
// l = (sin A cos h, cos A cos h, sin h) for light azimuth A and altitude h.
#include "perspective/render.hpp"

#include <algorithm>
#include <cmath>

#include "validate.hpp"

namespace perspective {

using internal::require;

void hillshade(const Grid& dem, float* out, const HillshadeOptions& options) {
    require(dem.data != nullptr && dem.rows >= 1 && dem.cols >= 1 && out != nullptr,
            "dem: the DEM must have at least one cell");
    const double det = options.dx_dcol * options.dy_drow - options.dx_drow * options.dy_dcol;
    require(std::isfinite(det) && det != 0.0, "hillshade: the grid's cell vectors must not be parallel");
    // (dz/dcol, dz/drow) = J^T (dz/dx, dz/dy), so (dz/dx, dz/dy) = J^-T (dz/dcol, dz/drow).
    const double a = options.dy_drow / det, b = -options.dy_dcol / det;
    const double c = -options.dx_drow / det, d = options.dx_dcol / det;
    const double lx = std::sin(options.light_azimuth) * std::cos(options.light_altitude);
    const double ly = std::cos(options.light_azimuth) * std::cos(options.light_altitude);
    const double lz = std::sin(options.light_altitude);
    const int rows = dem.rows, cols = dem.cols;
    for (int i = 0; i < rows; ++i) {
        for (int j = 0; j < cols; ++j) {
            const float centre = dem.at(i, j);
            float* target = out + static_cast<std::size_t>(i) * cols + j;
            if (std::isnan(centre)) {
                *target = NAN;
                continue;
            }
            auto z = [&](int di, int dj) {
                const int ii = std::clamp(i + di, 0, rows - 1);
                const int jj = std::clamp(j + dj, 0, cols - 1);
                const float v = dem.at(ii, jj);
                return std::isnan(v) ? static_cast<double>(centre) : static_cast<double>(v);
            };
            // Horn's weights over the 3 x 3 neighbourhood, per unit of node spacing.
            const double dz_dcol = ((z(-1, 1) + 2 * z(0, 1) + z(1, 1)) - (z(-1, -1) + 2 * z(0, -1) + z(1, -1))) / 8.0;
            const double dz_drow = ((z(1, -1) + 2 * z(1, 0) + z(1, 1)) - (z(-1, -1) + 2 * z(-1, 0) + z(-1, 1))) / 8.0;
            const double zx = a * dz_dcol + b * dz_drow;
            const double zy = c * dz_dcol + d * dz_drow;
            const double lambert = (-zx * lx - zy * ly + lz) / std::sqrt(zx * zx + zy * zy + 1.0);
            *target = static_cast<float>(255.0 * std::max(0.0, lambert));
        }
    }
}

}  // namespace perspective
