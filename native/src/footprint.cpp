// The footprint of a view (footprint.hpp): every cell of the DEM window is
// projected by the collinearity equations of the camera and tested against the
// rising skyline the core recorded for the two columns that bracket it.
#include "perspective/footprint.hpp"

#include <algorithm>
#include <cmath>
#include <thread>
#include <vector>

namespace perspective {
namespace {

// Index i of the lattice interval [v[i], v[i + 1]] that holds t (clamped to the ends).
int interval(const double* v, int n, double t) {
    if (n < 2) return 0;
    const int i = static_cast<int>(std::upper_bound(v, v + n, t) - v) - 1;
    return std::clamp(i, 0, n - 2);
}

}  // namespace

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
    Projector project{camera};

    // Frame (x, y) of window node (r, c), bilinear in the lattice.
    void frame_point(int r, int c, double& fx, double& fy) const {
        const int i = interval(lattice.rows, lattice.nrows, r);
        const int i1 = lattice.nrows > 1 ? i + 1 : i;
        const double b = i1 > i ? (r - lattice.rows[i]) / (lattice.rows[i1] - lattice.rows[i]) : 0.0;
        const int j = interval(lattice.cols, lattice.ncols, c);
        const int j1 = lattice.ncols > 1 ? j + 1 : j;
        const double a = j1 > j ? (c - lattice.cols[j]) / (lattice.cols[j1] - lattice.cols[j]) : 0.0;
        const auto lerp = [&](const double* v) {
            const double top = v[i * lattice.ncols + j] * (1 - a) + v[i * lattice.ncols + j1] * a;
            const double bottom = v[i1 * lattice.ncols + j] * (1 - a) + v[i1 * lattice.ncols + j1] * a;
            return top * (1 - b) + bottom * b;
        };
        fx = lerp(lattice.x);
        fy = lerp(lattice.y);
    }

    // The value of cell (r, c): outside, unseen, or its distance class 1..16.
    std::uint8_t cell(int r, int c, ProfileCursor& cursor) const {
        const int width = camera.image_width, height = camera.image_height;
        double fx = 0.0, fy = 0.0;
        frame_point(r, c, fx, fy);
        const double d = std::hypot(fx, fy);
        const double z = heights.at(r, c);
        if (!(d > 0.0 && d <= options.reach) || std::isnan(z)) return footprint_outside;
        const double dz = z - options.eye - options.drop_factor * d * d;
        const ImagePoint point = project(fx, fy, dz);  // the collinearity equations (camera.hpp)
        if (camera.projection == Projection::Planar && !(point.depth > 1e-9 * d)) return footprint_outside;
        const double col = point.col, row = point.row, tangent = dz / d;
        if (!(col >= 0.0 && col < width && row >= 0.0 && row < height)) return footprint_outside;
        if (classes[static_cast<std::size_t>(row) * width + static_cast<int>(col)] == gap) return footprint_unseen;
        const int left = std::clamp(static_cast<int>(std::floor(col - 0.5)), 0, width - 1);
        const int right = std::min(left + 1, width - 1);
        const double w = std::clamp(col - 0.5 - left, 0.0, 1.0);
        const double m_left = cursor.highest_before(left, d), m_right = cursor.highest_before(right, d);
        double bound = m_left;
        if (std::isinf(m_left)) bound = m_right;
        else if (!std::isinf(m_right)) bound = (1.0 - w) * m_left + w * m_right;
        if (!(tangent >= bound)) return footprint_unseen;
        const auto* end = options.breaks.data() + options.breaks.size();
        return static_cast<std::uint8_t>(std::upper_bound(options.breaks.data(), end, d) - options.breaks.data() + 1);
    }

    // Window rows [first, last), with a cursor of their own.
    void rows(int first, int last) const {
        ProfileCursor cursor(profile);
        for (int r = first; r < last; ++r) {
            for (int c = 0; c < heights.cols; ++c) out[static_cast<std::size_t>(r) * heights.cols + c] = cell(r, c, cursor);
        }
    }
};

}  // namespace

void footprint(const Grid& heights, const NodeLattice& lattice, const Camera& camera, const ProfileView& profile,
               const std::uint8_t* classes, std::uint8_t gap, const FootprintOptions& options, std::uint8_t* out) {
    const Footprinter job{heights, lattice, camera, profile, classes, gap, options, out};
    // Bands of rows on every core: each cell is independent of the others.
    const int rows = heights.rows;
    const int threads = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, std::max(1, rows / 64));
    std::vector<std::thread> pool;
    for (int k = 1; k < threads; ++k) {
        pool.emplace_back([&job, rows, threads, k] { job.rows(rows * k / threads, rows * (k + 1) / threads); });
    }
    job.rows(0, rows / threads);
    for (auto& thread : pool) thread.join();
}

}  // namespace perspective
