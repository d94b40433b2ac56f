// The bounds of bounds.hpp: the max levels over a box, each segment's and each group's bound of the
// elevation from there to the reach (a suffix maximum of elevation_bound over the segments), and the
// hidden-stretch test, exact on the bilinear surface where it can be:
//   row(d) > R  where  q(u) - e (da + u) < 0,  e = (H/2 - R) / s,
// q(u) the height less the eye and the drop (cell_walk.hpp), quadratic in each cell.
#include "bounds.hpp"

namespace perspective::internal {
namespace {
constexpr double infinity = std::numeric_limits<double>::infinity();
}  // namespace

double MaxHeightBound::level_top(int k, double col_min, double col_max, double row_min, double row_max) const {
    const Pyramid* levels = level_max_[k];
    if (levels == nullptr) return infinity;
    const Grid& base = levels->level(0);
    // Level k's coordinates of the box's corners, as the sampler computes them: a read there takes the
    // two nodes around each coordinate, which must lie on the grid.
    const double scale = schedule_->level_scale[k], offset = schedule_->level_offset[k];
    const double lo_col = node_floor((col_min - offset) * scale - origin_col_[k]);
    const double hi_col = node_floor((col_max - offset) * scale - origin_col_[k]) + 1.0;
    const double lo_row = node_floor((row_min - offset) * scale - origin_row_[k]);
    const double hi_row = node_floor((row_max - offset) * scale - origin_row_[k]) + 1.0;
    if (!(lo_col >= 0.0 && lo_row >= 0.0 && hi_col <= base.cols - 1.0 && hi_row <= base.rows - 1.0)) return infinity;
    return top_over(*levels, static_cast<int>(lo_col), static_cast<int>(hi_col), static_cast<int>(lo_row),
                    static_cast<int>(hi_row));
}

double MaxHeightBound::top_in_box(double col_min, double col_max, double row_min, double row_max, int level_lo,
                                  int level_hi) const {
    if (per_level_) {
        // Each level bounds only its own reads, inside its grid: elsewhere nothing is known.
        double top = -infinity;
        for (int k = level_lo; k <= level_hi && top < infinity; ++k) {
            top = std::max(top, level_top(k, col_min, col_max, row_min, row_max));
        }
        return top;
    }
    const Pyramid& levels = *levels_;
    const Grid& base = levels.level(0);
    // Level-0 nodes a read can touch: the two around each coordinate, or 2^(L+1) each way at level L
    // (the coarsest level read covers the finer ones).
    const double reach_nodes = level_hi > 0 ? std::ldexp(1.0, level_hi + 1) : 0.0;
    const double lo_col = std::max(0.0, node_floor(col_min - reach_nodes));
    const double hi_col = std::min(base.cols - 1.0, node_floor(col_max + reach_nodes) + 1.0);
    const double lo_row = std::max(0.0, node_floor(row_min - reach_nodes));
    const double hi_row = std::min(base.rows - 1.0, node_floor(row_max + reach_nodes) + 1.0);
    if (!(lo_col <= hi_col && lo_row <= hi_row)) return -infinity;
    return top_over(levels, static_cast<int>(lo_col), static_cast<int>(hi_col), static_cast<int>(lo_row),
                    static_cast<int>(hi_row));
}

double SegmentBound::top(int m, const ColumnPath* paths, int sides, double widen) const {
    double col_min = infinity, col_max = -infinity, row_min = infinity, row_max = -infinity;
    for (int side = 0; side < sides; ++side) {
        for (int knot = m; knot <= m + 1; ++knot) {
            const double c = paths[side].col[knot], r = paths[side].row[knot];
            if (!(std::isfinite(c) && std::isfinite(r))) return NAN;
            col_min = std::min(col_min, c);
            col_max = std::max(col_max, c);
            row_min = std::min(row_min, r);
            row_max = std::max(row_max, r);
        }
    }
    return heights_.top_in_box(col_min - widen, col_max + widen, row_min - widen, row_max + widen,
                               schedule_.level_at(m * schedule_.knot_step), schedule_.level_at(end(m)));
}

GroupBound::GroupBound(const Camera& camera, const Options& options, const DistanceSchedule& schedule, int max_columns)
    : camera_(camera), schedule_(schedule) {
    tangent.resize(schedule.segments);
    for (ColumnPath& path : outer_) path.resize(schedule.knots);
    // Azimuths of neighbouring columns are a pixel angle apart: `spread` metres apart at the reach.
    const double spread = camera.pixel_mm() / camera.focal_length_mm * options.reach;
    columns_ = static_cast<int>(std::clamp(options.cell_size / spread, 1.0, static_cast<double>(max_columns)));
}

bool GroupBound::bound(int first, int last, const FrameMap& map, const SegmentBound& segments) {
    const int outer[2] = {first, last};
    for (int side = 0; side < 2; ++side) {
        const double azimuth = camera_.azimuth + camera_.column_angle(outer[side]);
        outer_[side].place(map, schedule_, std::sin(azimuth), std::cos(azimuth));
    }
    double suffix = -infinity;
    for (int m = schedule_.segments - 1; m >= 0; --m) {
        const double top = segments.top(m, outer_, 2, 1.0);
        if (std::isnan(top)) return false;
        if (top > -infinity) suffix = std::max(suffix, segments.tangent(m, top));
        tangent[m] = suffix;
    }
    return true;
}

void ColumnBound::set(const GroupBound& group, const SegmentBound& segments, const ColumnPath& path,
                      const ColumnProjection& projection) {
    const int count = static_cast<int>(rows.size());
    if (group.bounded) {
        for (int m = 0; m < count; ++m) rows[m] = projection.row(group.tangent[m]);
        return;
    }
    double suffix = -infinity;
    for (int m = count - 1; m >= 0; --m) {
        const double top = segments.top(m, &path, 1, 0.0);  // NaN (off the frame map) adds nothing
        if (top > -infinity) suffix = std::max(suffix, segments.tangent(m, top));
        rows[m] = projection.row(suffix);
    }
}

Stretch StretchTest::test(const ScheduleStep& start, const ScheduleStep& end, double lowest_useful_row) const {
    Stretch stretch;
    double c0, r0, c1, r1;
    path_.position(start, c0, r0);
    path_.position(end, c1, r1);
    stretch.hidden_up_to = start.distance;
    if (start.level == end.level) {
        // Where the exact test can decide, the box's bound (never below the surface) adds nothing.
        const Surface surface = surface_below(start, end, c0, r0, c1, r1, lowest_useful_row, &stretch.hidden_up_to);
        if (surface != Surface::Unknown) {
            stretch.hidden = surface == Surface::Below;
            return stretch;
        }
    }
    double col_min = std::min(c0, c1), col_max = std::max(c0, c1);
    double row_min = std::min(r0, r1), row_max = std::max(r0, r1);
    for (int m = start.knot + 1; m <= end.knot; ++m) {
        col_min = std::min(col_min, path_.col[m]);
        col_max = std::max(col_max, path_.col[m]);
        row_min = std::min(row_min, path_.row[m]);
        row_max = std::max(row_max, path_.row[m]);
    }
    if (!(std::isfinite(col_min) && std::isfinite(col_max) && std::isfinite(row_min) && std::isfinite(row_max))) {
        return stretch;
    }
    const double top = heights_.top_in_box(col_min, col_max, row_min, row_max, start.level, end.level);
    stretch.hidden = top == -infinity || row_bound(projection_, top, start.distance, end.distance) > lowest_useful_row;
    return stretch;
}

Surface StretchTest::surface_below(const ScheduleStep& start, const ScheduleStep& end, double c0, double r0, double c1,
                                   double r1, double lowest_useful_row, double* hidden_up_to) const {
    if (!(walk_.pieces_between(start, end, c0, r0, c1, r1) <= max_surface_pieces)) return Surface::Unknown;
    // Row > lowest_useful_row where (z - eye - c d^2) / d < e, e = (H/2 - lowest_useful_row) / scale: the
    // height less the eye, the curvature drop and e d must stay below 0, with a margin for rounding (the
    // samples compute the same heights in another order).
    const double e = projection_.tangent(lowest_useful_row);
    const double margin = -1e-6 * (1.0 + std::abs(eye_) + std::abs(e) * end.distance);
    return walk_.walk_path(start, end, [&](double da, double w, double f0, double f1, double f2) {
        // q(u) - e (da + u) = g0 + g1 u + f2 u^2, highest at an end or at the vertex.
        const double g0 = f0 - e * da, g1 = f1 - e;
        double highest = std::max(g0, g0 + w * (g1 + w * f2));
        if (f2 < 0.0) {
            const double vertex = -g1 / (2.0 * f2);
            if (vertex > 0.0 && vertex < w) highest = std::max(highest, g0 + vertex * (g1 + vertex * f2));
        }
        if (!(highest < margin)) return false;
        *hidden_up_to = da + w;
        return true;
    });
}

}  // namespace perspective::internal
