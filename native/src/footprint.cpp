// The footprint of a view (footprint.hpp): every cell of the DEM window is
// projected by the collinearity equations of the camera and tested against the
// rising skyline the core recorded for the two columns that bracket it, each up to
// where its ray enters the cell.
#include "perspective/footprint.hpp"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "row_bands.hpp"

namespace perspective {
namespace {

// Index i of the lattice interval [v[i], v[i + 1]] that holds t (clamped to the ends).
int interval(const double* v, int n, double t) {
    if (n < 2) return 0;
    const int i = static_cast<int>(std::upper_bound(v, v + n, t) - v) - 1;
    return std::clamp(i, 0, n - 2);
}

}  // namespace

// The cell is the parallelogram p + s (cx, cy) + t (rx, ry), |s|, |t| <= 1/2. A point tau (ux, uy)
// of the ray has cell coordinates (s, t) = J^-1 (tau u - p) = tau a - b, J = [c r] the axes (a = J^-1 u,
// b = J^-1 p, by Cramer's rule), and lies in the cell while both are within 1/2: the ray holds the
// cell over the intersection of the two intervals of tau these give, and enters it at its start.
double entry_distance(double ux, double uy, double px, double py, double cx, double cy, double rx, double ry) {
    const double det = cx * ry - rx * cy;
    if (!(std::abs(det) > 0.0)) return INFINITY;
    const double as = (ux * ry - rx * uy) / det, at = (cx * uy - ux * cy) / det;
    const double bs = (px * ry - rx * py) / det, bt = (cx * py - px * cy) / det;
    double enter = -INFINITY, leave = INFINITY;
    for (const auto& [slope, offset] : {std::pair{as, bs}, std::pair{at, bt}}) {
        if (slope == 0.0) {
            if (std::abs(offset) > 0.5) return INFINITY;  // parallel to the sides, and outside them
            continue;
        }
        const double one = (offset - 0.5) / slope, other = (offset + 0.5) / slope;
        enter = std::max(enter, std::min(one, other));
        leave = std::min(leave, std::max(one, other));
    }
    if (!(enter <= leave && leave > 0.0)) return INFINITY;
    return std::max(enter, 0.0);
}

ProfileView ProfileView::of(const SkylineProfile& profile) {
    ProfileView view;
    for (std::size_t k = 0; k < profile.distance.size(); ++k) {
        view.distance.push_back(profile.distance[k].data());
        view.tangent.push_back(profile.tangent[k].data());
        view.count.push_back(static_cast<std::int64_t>(profile.distance[k].size()));
    }
    return view;
}

ProfileView ProfileView::concatenated(const std::int64_t* offsets, const double* distance, const double* tangent,
                                      int columns) {
    ProfileView view;
    for (int k = 0; k < columns; ++k) {
        view.distance.push_back(distance + offsets[k]);
        view.tangent.push_back(tangent + offsets[k]);
        view.count.push_back(offsets[k + 1] - offsets[k]);
    }
    return view;
}

double ProfileCursor::highest_before(int k, double d) {
    const double* first = p_.distance[k];
    const std::int64_t n = p_.count[k];
    std::int64_t lo = 0, hi = n;  // the count of entries below d lies in [lo, hi]
    const std::int64_t h = std::min<std::int64_t>(at_[k], n);
    if (h < n && first[h] < d) {  // forward from h: entries h .. lo - 1 are below d
        std::int64_t step = 1;
        lo = h + 1;
        while (lo + step - 1 < n && first[lo + step - 1] < d) {
            lo += step;
            step *= 2;
        }
        hi = std::min(n, lo + step - 1);
    } else if (h > 0 && first[h - 1] >= d) {  // backward from h: entries hi .. h - 1 are at d or beyond
        std::int64_t step = 1;
        hi = h - 1;
        while (hi - step >= 0 && first[hi - step] >= d) {
            hi -= step;
            step *= 2;
        }
        lo = std::max<std::int64_t>(0, hi - step + 1);
    } else {
        lo = hi = h;
    }
    const std::int64_t below = std::lower_bound(first + lo, first + hi, d) - first;
    at_[k] = below;
    return below == 0 ? -INFINITY : p_.tangent[k][below - 1];
}

namespace {

struct Footprinter {
    const Grid& heights;
    const NodeLattice& lattice;
    const Camera& camera;
    const ProfileView& profile;
    const std::uint8_t* classes;
    std::uint8_t gap;
    const FootprintOptions& options;
    std::uint8_t* out;
    std::vector<double> column_x, column_y;  // each image column's direction in the frame (sin, cos of its azimuth)

    // Window rows [first, last), with the cursor of their thread. A row's lattice interval and
    // weight are found once; its columns walk the lattice's column intervals forward (the
    // interval std::upper_bound would give). What the loop reads is held in locals: the
    // byte stores to `out` may alias any memory, so fields read through references would be
    // loaded again after each store.
    void rows(int first, int last, ProfileCursor& cursor) const {
        const Projector project(camera);
        const bool planar = camera.projection == Projection::Planar;
        const int width = camera.image_width, height = camera.image_height, ncols = heights.cols;
        const double eye = options.eye, drop_factor = options.drop_factor, reach = options.reach;
        const double* breaks = options.breaks.data();
        const double* breaks_end = breaks + options.breaks.size();
        const double *lx = lattice.x, *ly = lattice.y, *lcols = lattice.cols;
        const int lnc = lattice.ncols, last_interval = lattice.ncols - 2;
        const float* z_data = heights.data;
        const double *ux = column_x.data(), *uy = column_y.data();
        // The value of the cell whose centre is at frame point (fx, fy), height z, its window axes
        // spanning (cx, cy) per column and (rx, ry) per row in the frame: outside, unseen, or its
        // distance class 1..16.
        const auto cell = [&](double fx, double fy, double z, double cx, double cy, double rx,
                              double ry) -> std::uint8_t {
            const double d = std::sqrt(fx * fx + fy * fy);  // no overflow: frame metres are far below 1e150
            if (!(d > 0.0 && d <= reach) || std::isnan(z)) return footprint_outside;
            const double dz = z - eye - drop_factor * d * d;
            const ImagePoint point = project(fx, fy, dz);  // the collinearity equations (camera.hpp)
            if (planar && !(point.depth > 1e-9 * d)) return footprint_outside;
            const double col = point.col, row = point.row, tangent = dz / d;
            if (!(col >= 0.0 && col < width && row >= 0.0 && row < height)) return footprint_outside;
            if (classes[static_cast<std::size_t>(row) * width + static_cast<int>(col)] == gap) return footprint_unseen;
            const int left = std::clamp(static_cast<int>(std::floor(col - 0.5)), 0, width - 1);
            const int right = std::min(left + 1, width - 1);
            const double w = std::clamp(col - 0.5 - left, 0.0, 1.0);
            // Each column's terrain counts up to where its ray enters the cell (all of it out to d if
            // the ray passes by the cell, as it may where columns lie wider apart than cells).
            const double near_left = std::min(d, entry_distance(ux[left], uy[left], fx, fy, cx, cy, rx, ry));
            const double near_right = std::min(d, entry_distance(ux[right], uy[right], fx, fy, cx, cy, rx, ry));
            const double m_left = cursor.highest_before(left, near_left);
            const double m_right = cursor.highest_before(right, near_right);
            double bound = m_left;
            if (std::isinf(m_left)) bound = m_right;
            else if (!std::isinf(m_right)) bound = (1.0 - w) * m_left + w * m_right;
            if (!(tangent >= bound)) return footprint_unseen;
            return static_cast<std::uint8_t>(std::upper_bound(breaks, breaks_end, d) - breaks + 1);
        };
        for (int r = first; r < last; ++r) {
            const int i = interval(lattice.rows, lattice.nrows, r);
            const int i1 = lattice.nrows > 1 ? i + 1 : i;
            const double b = i1 > i ? (r - lattice.rows[i]) / (lattice.rows[i1] - lattice.rows[i]) : 0.0;
            const double *x_top = lx + i * lnc, *x_bottom = lx + i1 * lnc;
            const double *y_top = ly + i * lnc, *y_bottom = ly + i1 * lnc;
            const float* z_row = z_data + static_cast<std::size_t>(r) * ncols;
            std::uint8_t* out_row = out + static_cast<std::size_t>(r) * ncols;
            int j = 0;
            for (int c = 0; c < ncols; ++c) {
                while (j < last_interval && lcols[j + 1] <= c) ++j;
                const int j1 = lnc > 1 ? j + 1 : j;
                const double a = j1 > j ? (c - lcols[j]) / (lcols[j1] - lcols[j]) : 0.0;
                // The frame point of node (r, c), bilinear in the lattice.
                const double fx = (x_top[j] * (1 - a) + x_top[j1] * a) * (1 - b) +
                                  (x_bottom[j] * (1 - a) + x_bottom[j1] * a) * b;
                const double fy = (y_top[j] * (1 - a) + y_top[j1] * a) * (1 - b) +
                                  (y_bottom[j] * (1 - a) + y_bottom[j1] * a) * b;
                // The cell's axes: the lattice's derivatives along the window's columns and rows.
                const double dc = j1 > j ? lcols[j1] - lcols[j] : 0.0;
                const double dr = i1 > i ? lattice.rows[i1] - lattice.rows[i] : 0.0;
                double cx = 0.0, cy = 0.0, rx = 0.0, ry = 0.0;
                if (dc > 0.0 && dr > 0.0) {
                    cx = ((x_top[j1] - x_top[j]) * (1 - b) + (x_bottom[j1] - x_bottom[j]) * b) / dc;
                    cy = ((y_top[j1] - y_top[j]) * (1 - b) + (y_bottom[j1] - y_bottom[j]) * b) / dc;
                    rx = ((x_bottom[j] - x_top[j]) * (1 - a) + (x_bottom[j1] - x_top[j1]) * a) / dr;
                    ry = ((y_bottom[j] - y_top[j]) * (1 - a) + (y_bottom[j1] - y_top[j1]) * a) / dr;
                }
                out_row[c] = cell(fx, fy, z_row[c], cx, cy, rx, ry);
            }
        }
    }
};

}  // namespace

void footprint(const Grid& heights, const NodeLattice& lattice, const Camera& camera, const ProfileView& profile,
               const std::uint8_t* classes, std::uint8_t gap, const FootprintOptions& options, std::uint8_t* out) {
    Footprinter job{heights, lattice, camera, profile, classes, gap, options, out, {}, {}};
    for (int k = 0; k < camera.image_width; ++k) {
        const double azimuth = camera.azimuth + camera.column_angle(k);
        job.column_x.push_back(std::sin(azimuth));
        job.column_y.push_back(std::cos(azimuth));
    }
    // Each cell is independent of the others; the rows outside the view cost little, so the rows go out
    // in bands, each thread with its own cursor.
    internal::in_row_bands(heights.rows, 8, [&] {
        return [&job, cursor = ProfileCursor(profile)](int first, int last) mutable { job.rows(first, last, cursor); };
    });
}

}  // namespace perspective
