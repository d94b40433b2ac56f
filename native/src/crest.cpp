// Crest and terrain-edge location (crest.hpp): the exact crest on the bilinear surface, the
// golden-section search where it cannot be walked, and the bisection for the end of the terrain.
#include "crest.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace perspective::internal {
namespace {
constexpr double infinity = std::numeric_limits<double>::infinity();
constexpr double inverse_golden = 0.6180339887498949;  // 1 / phi
constexpr int golden_iterations = 16;                  // shrinks a bracket to 0.618^16 = 5e-4 of its width (bisection: 2e-5)
}  // namespace

bool CrestLocator::may_show(const TerrainSample& previous, const TerrainSample& next, double skyline) const {
    if (!heights_.available()) return true;
    const int k = std::max(previous.level, next.level);
    // Level-0 positions of the samples, one node wider each side for the lattice's bend between them.
    const int p = previous.level, n = next.level;
    const double pc = (previous.level_col + schedule_.origin_col[p]) / schedule_.level_scale[p] + schedule_.level_offset[p];
    const double pr = (previous.level_row + schedule_.origin_row[p]) / schedule_.level_scale[p] + schedule_.level_offset[p];
    const double nc = (next.level_col + schedule_.origin_col[n]) / schedule_.level_scale[n] + schedule_.level_offset[n];
    const double nr = (next.level_row + schedule_.origin_row[n]) / schedule_.level_scale[n] + schedule_.level_offset[n];
    const double top = heights_.top_in_box(std::min(pc, nc) - 1.0, std::max(pc, nc) + 1.0, std::min(pr, nr) - 1.0,
                                           std::max(pr, nr) + 1.0, std::min(p, n), k);
    return top > -infinity && !(row_bound(projection_, top, previous.distance, next.distance) > skyline);
}

bool CrestLocator::exact_crest(double a, double b, double& best) const {
    const ScheduleStep start = schedule_.step(a), end = schedule_.step(b);
    if (start.level != end.level) return false;
    double c0, r0, c1, r1;
    path_.position(start, c0, r0);
    path_.position(end, c1, r1);
    if (!(walk_.pieces_between(start, end, c0, r0, c1, r1) <= max_surface_pieces)) return false;
    double highest = -infinity;
    const auto piece = [&](double da, double w, double f0, double f1, double f2) {
        const auto consider = [&](double u) {
            const double tangent = (f0 + u * (f1 + u * f2)) / (da + u);
            if (tangent > highest) {
                highest = tangent;
                best = da + u;
            }
        };
        consider(0.0);
        consider(w);
        if (f2 != 0.0) {
            const double square = da * da + (f0 - f1 * da) / f2;
            if (square > 0.0) {
                const double u = std::sqrt(square) - da;
                if (u > 0.0 && u < w) consider(u);
            }
        }
        return true;
    };
    return walk_.walk_path(start, end, piece) != Surface::Unknown && highest > -infinity;
}

TerrainSample CrestLocator::locate(double a, double b) {
    double highest = 0.0;
    if (exact_crest(a, b, highest)) return sampler_.evaluate(highest);
    double x1 = b - inverse_golden * (b - a);
    double x2 = a + inverse_golden * (b - a);
    TerrainSample s1 = sampler_.evaluate(x1);
    TerrainSample s2 = sampler_.evaluate(x2);
    for (int i = 0; i < golden_iterations; ++i) {
        if (s1.row < s2.row) {
            b = x2;
            x2 = x1;
            s2 = s1;
            x1 = b - inverse_golden * (b - a);
            s1 = sampler_.evaluate(x1);
        } else {
            a = x1;
            x1 = x2;
            s1 = s2;
            x2 = a + inverse_golden * (b - a);
            s2 = sampler_.evaluate(x2);
        }
    }
    return s1.row < s2.row ? s1 : s2;
}

TerrainSample CrestLocator::terrain_end(const TerrainSample& valid, double invalid) {
    TerrainSample found = valid;
    double lo = valid.distance, hi = invalid;
    for (int i = 0; i < golden_iterations; ++i) {
        const double mid = 0.5 * (lo + hi);
        TerrainSample s = sampler_.evaluate(mid);
        if (s.valid) {
            found = s;
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return found;
}

}  // namespace perspective::internal
