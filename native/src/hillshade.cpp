// The hillshade of a DEM grid: Horn's 3 x 3 gradient (Horn 1981, "Hill shading and the reflectance
// map", Proc. IEEE 69(1)) turned into the frame's metres by the grid's cell vectors J = d(x, y)/d(col, row),
//   (dz/dx, dz/dy) = J^-T (dz/dcol, dz/drow),
// and Lambert's law: shade = 255 max(0, n . l), n = (-dz/dx, -dz/dy, 1) / |.|,
// l = (sin A cos h, cos A cos h, sin h) for light azimuth A and altitude h.
#include "perspective/render.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <emmintrin.h>

#include "hillshade.hpp"
#include "row_bands.hpp"
#include "validate.hpp"

namespace perspective {

using internal::require;

void hillshade(const Grid& dem, float* out, const HillshadeOptions& options) {
    require(dem.data != nullptr && dem.rows >= 1 && dem.cols >= 1 && out != nullptr,
            "dem: the DEM must have at least one cell");
    const double det = internal::HillshadeModel::determinant(options);
    require(std::isfinite(det) && det != 0.0, "hillshade: the grid's cell vectors must not be parallel");
    // (dz/dcol, dz/drow) = J^T (dz/dx, dz/dy), so (dz/dx, dz/dy) = J^-T (dz/dcol, dz/drow).
    const internal::HillshadeModel model(options);
    const double a = model.a, b = model.b, c = model.c, d = model.d, lx = model.lx, ly = model.ly, lz = model.lz;
    const int rows = dem.rows, cols = dem.cols;
    // HillshadeModel::horn at two neighbouring inner nodes at once (up, centre and down point at the first node's
    // column in the rows above, at and below it), in SSE2: the same operations in the same order, each
    // correctly rounded, so the same values bit for bit.
    const __m128d va = _mm_set1_pd(a), vb = _mm_set1_pd(b), vc = _mm_set1_pd(c), vd = _mm_set1_pd(d);
    const __m128d vlx = _mm_set1_pd(lx), vly = _mm_set1_pd(ly), vlz = _mm_set1_pd(lz);
    const __m128d two = _mm_set1_pd(2.0), eighth = _mm_set1_pd(8.0), one = _mm_set1_pd(1.0);
    const __m128d full = _mm_set1_pd(255.0), zero = _mm_setzero_pd(), sign = _mm_set1_pd(-0.0);
    const auto pair = [](const float* q) {  // q[0], q[1] as doubles
        return _mm_cvtps_pd(_mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(q))));
    };
    const auto shade_pair = [&](const float* up, const float* centre, const float* down, float* target) {
        const __m128d nw = pair(up - 1), n = pair(up), ne = pair(up + 1);
        const __m128d w = pair(centre - 1), e = pair(centre + 1);
        const __m128d sw = pair(down - 1), s = pair(down), se = pair(down + 1);
        const __m128d dz_dcol = _mm_div_pd(_mm_sub_pd(_mm_add_pd(_mm_add_pd(ne, _mm_mul_pd(two, e)), se),
                                                      _mm_add_pd(_mm_add_pd(nw, _mm_mul_pd(two, w)), sw)),
                                           eighth);
        const __m128d dz_drow = _mm_div_pd(_mm_sub_pd(_mm_add_pd(_mm_add_pd(sw, _mm_mul_pd(two, s)), se),
                                                      _mm_add_pd(_mm_add_pd(nw, _mm_mul_pd(two, n)), ne)),
                                           eighth);
        const __m128d zx = _mm_add_pd(_mm_mul_pd(va, dz_dcol), _mm_mul_pd(vb, dz_drow));
        const __m128d zy = _mm_add_pd(_mm_mul_pd(vc, dz_dcol), _mm_mul_pd(vd, dz_drow));
        const __m128d numerator =
            _mm_add_pd(_mm_sub_pd(_mm_mul_pd(_mm_xor_pd(zx, sign), vlx), _mm_mul_pd(zy, vly)), vlz);
        const __m128d norm = _mm_sqrt_pd(_mm_add_pd(_mm_add_pd(_mm_mul_pd(zx, zx), _mm_mul_pd(zy, zy)), one));
        // max(lambert, 0) is lambert > 0 ? lambert : 0, as std::max(0.0, lambert) in HillshadeModel::shade.
        const __m128d lit = _mm_mul_pd(full, _mm_max_pd(_mm_div_pd(numerator, norm), zero));
        _mm_storel_pi(reinterpret_cast<__m64*>(target), _mm_cvtpd_ps(lit));
    };
    // Whether row i holds a node without data: a row whose neighbourhood has none takes the
    // branch-free loop below, which the compiler turns into vector code.
    std::vector<char> row_has_nodata(static_cast<std::size_t>(rows), 0);
    internal::in_row_bands(rows, 256, [&] {
        return [&](int first, int last) {
            for (int i = first; i < last; ++i) {
                const float* p = dem.data + static_cast<std::size_t>(i) * cols;
                bool missing = false;
                for (int j = 0; j < cols; ++j) {
                    const float zero = p[j] - p[j];  // NaN for a NaN or an infinite node
                    missing |= zero != zero;
                }
                row_has_nodata[static_cast<std::size_t>(i)] = missing;
            }
        };
    });
    // Rows [first, last): each node is independent of the others, so bands of rows go to every core.
    // An inner node whose 8 neighbours all have data takes them as they are (the same sums as
    // HillshadeModel::at's, without its clamps and tests); the others go through it.
    const auto shade_rows = [&](int first, int last) {
        for (int i = first; i < last; ++i) {
            const float* p = dem.data + static_cast<std::size_t>(i) * cols;
            float* target = out + static_cast<std::size_t>(i) * cols;
            const bool inner_row = i > 0 && i < rows - 1;
            if (inner_row && cols > 2 && !row_has_nodata[i - 1] && !row_has_nodata[i] && !row_has_nodata[i + 1]) {
                const float* up = p - cols;
                const float* down = p + cols;
                int j = 1;
                for (; j + 1 < cols - 1; j += 2) shade_pair(up + j, p + j, down + j, target + j);
                for (; j < cols - 1; ++j) {
                    target[j] = model.horn(up[j - 1], up[j], up[j + 1], p[j - 1], p[j + 1], down[j - 1], down[j], down[j + 1]);
                }
                target[0] = model.at(dem, i, 0);
                target[cols - 1] = model.at(dem, i, cols - 1);
                continue;
            }
            for (int j = 0; j < cols; ++j) {
                const float centre = p[j];
                if (std::isnan(centre)) {
                    target[j] = NAN;
                    continue;
                }
                if (inner_row && j > 0 && j < cols - 1) {
                    const float* up = p + j - cols;
                    const float* down = p + j + cols;
                    const double nw = up[-1], n = up[0], ne = up[1], w = p[j - 1], e = p[j + 1];
                    const double sw = down[-1], s = down[0], se = down[1];
                    if (!std::isnan(nw + n + ne + w + e + sw + s + se)) {
                        target[j] = model.horn(nw, n, ne, w, e, sw, s, se);
                        continue;
                    }
                }
                target[j] = model.at(dem, i, j);  // a neighbour off the grid or without data: the centre's height
            }
        }
    };
    internal::in_row_bands(rows, 32, [&] { return shade_rows; });
}

}  // namespace perspective
