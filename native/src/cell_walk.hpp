// Exact walks on the bilinear surface along a column's path. Within one lattice segment the path
// is straight, so within one cell of level k it runs at a = a0 + vc u, b = b0 + vr u (u metres
// from the stretch's start, vc and vr level cells per metre), and the bilinear height
//   z = z00 + a (z01 - z00) + b (z10 - z00) + a b (z00 - z01 - z10 + z11)
// is quadratic in u. Less the eye and the curvature drop c (da + u)^2 it is
//   q(u) = f0 + f1 u + f2 u^2,
//   f0 = z(0) - eye - c da^2,
//   f1 = vc dz_a + vr dz_b + (a0 vr + b0 vc) x - 2 c da,
//   f2 = vc vr x - c,
// which the hidden-stretch test (bounds.hpp) and the crest location (crest.hpp) take piece by piece.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include "column_path.hpp"
#include "scene.hpp"

namespace perspective::internal {

constexpr int max_surface_pieces = 8;  // cells of a path the exact tests (hidden, crest) walk at most

// What an exact walk found of the surface along a stretch of a column.
enum class Surface {
    Below,    // below what was tested, all along
    Above,    // above it (or within rounding of it) somewhere
    Unknown,  // not tested: too many cells, off the level's interior, or nodata
};

// The walk over one column's path on the mean levels of the DEM.
class CellWalk {
public:
    CellWalk(const Scene& scene, const ColumnPath& path, const LevelExtent& extent)
        : schedule_(*scene.schedule), path_(path), dem_(*scene.dem), extent_(extent), eye_(scene.eye) {}

    // walk_cells over the lattice segments from `start` to `end` (of one level of detail), spending
    // max_surface_pieces pieces at most.
    template <typename Piece>
    Surface walk_path(const ScheduleStep& start, const ScheduleStep& end, Piece&& piece) const {
        int pieces = max_surface_pieces;
        for (int m = start.knot; m <= end.knot; ++m) {
            const double d0 = std::max(start.distance, m * schedule_.knot_step);
            const double d1 = m == end.knot ? end.distance : std::min(end.distance, (m + 1) * schedule_.knot_step);
            if (!(d1 > d0)) continue;
            const Surface surface = walk_cells(m, d0, d1, start.level, pieces, piece);
            if (surface != Surface::Below) return surface;
        }
        return Surface::Below;
    }

    // The column's path through the cells of level k over distances [d0, d1] of lattice segment m, one
    // stretch in one cell at a time: piece(da, w, f0, f1, f2) gets the stretch [da, da + w] and q(u)'s
    // coefficients there. Unknown when the segment's knots are off the frame map, a stretch leaves the
    // level's interior or meets nodata, or `pieces` run out; Above as soon as piece returns false;
    // Below once every stretch is walked.
    template <typename Piece>
    Surface walk_cells(int m, double d0, double d1, int k, int& pieces, Piece&& piece) const {
        constexpr double infinity = std::numeric_limits<double>::infinity();
        const double scale = schedule_.level_scale[k], offset = schedule_.level_offset[k];
        const double origin_col = schedule_.origin_col[k], origin_row = schedule_.origin_row[k];
        const auto at_level = [&](double d, double& c, double& r) {
            path_.position(m, d * schedule_.inverse_knot_step - m, c, r);
            c = (c - offset) * scale - origin_col;
            r = (r - offset) * scale - origin_row;
        };
        double c0, r0, c1, r1;
        at_level(d0, c0, r0);
        at_level(d1, c1, r1);
        if (!(std::isfinite(c0) && std::isfinite(r0) && std::isfinite(c1) && std::isfinite(r1))) return Surface::Unknown;
        const double length = d1 - d0;
        const double vc = (c1 - c0) / length, vr = (r1 - r0) / length;  // level cells per metre
        // Distances (from d0) of the next column and row lines the path crosses, and between lines.
        const auto first_line = [&](double v, double p) {
            if (v > 0.0) return (node_floor(p) + 1.0 - p) / v;
            if (v < 0.0) return (-node_floor(-p) - 1.0 - p) / v;
            return infinity;
        };
        double next_c = first_line(vc, c0), next_r = first_line(vr, r0);
        const double every_c = vc != 0.0 ? 1.0 / std::abs(vc) : infinity;
        const double every_r = vr != 0.0 ? 1.0 / std::abs(vr) : infinity;
        const Grid& grid = dem_.level(k);
        const double curve = schedule_.drop_factor, eye = eye_;
        double u = 0.0;
        while (u < length) {
            if (--pieces < 0) return Surface::Unknown;
            const double next = std::min({next_c, next_r, length});
            const double middle = 0.5 * (u + next);
            const double cm = c0 + vc * middle, rm = r0 + vr * middle;
            if (!(cm >= 0.0 && rm >= 0.0 && cm < extent_.inner_col[k] && rm < extent_.inner_row[k])) {
                return Surface::Unknown;
            }
            const int j = static_cast<int>(cm), i = static_cast<int>(rm);
            const float* p = grid.data + static_cast<std::size_t>(i) * grid.cols + j;
            const double z00 = p[0], z01 = p[1], z10 = p[grid.cols], z11 = p[grid.cols + 1];
            if (std::isnan(z00 + z01 + z10 + z11)) return Surface::Unknown;
            // z along the piece: z = z00 + a (z01 - z00) + b (z10 - z00) + a b x, with a, b linear in u.
            const double a = c0 + vc * u - j, b = r0 + vr * u - i, x = z00 - z01 - z10 + z11;
            const double dz_a = z01 - z00, dz_b = z10 - z00, da = d0 + u;
            const double z = z00 + a * dz_a + b * dz_b + a * b * x;
            const double f0 = z - eye - curve * da * da;
            const double f1 = vc * dz_a + vr * dz_b + (a * vr + b * vc) * x - 2.0 * curve * da;
            const double f2 = vc * vr * x - curve;
            if (!piece(da, next - u, f0, f1, f2)) return Surface::Above;
            if (next == next_c) next_c += every_c;
            if (next == next_r) next_r += every_r;
            u = next;
        }
        return Surface::Below;
    }

    // The pieces that walk_cells would take from `start` (DEM position c0, r0) to `end` (c1, r1) at
    // start's level: the cell lines the path crosses, and the lattice knots, plus one; +inf where a
    // position is unknown (off the frame map).
    [[gnu::pure]] double pieces_between(const ScheduleStep& start, const ScheduleStep& end, double c0, double r0, double c1,
                          double r1) const;

private:
    const DistanceSchedule& schedule_;
    const ColumnPath& path_;
    const Pyramid& dem_;
    const LevelExtent& extent_;
    double eye_;
};

}  // namespace perspective::internal
