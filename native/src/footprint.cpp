// The footprint of a view (footprint.hpp): every cell of the DEM window is
// projected by the collinearity equations of the camera and tested against the
// rising skyline the core recorded for the two columns that bracket it.
#include "perspective/footprint.hpp"

#include <algorithm>
#include <cmath>

namespace perspective {
namespace {

constexpr double pi = 3.14159265358979323846;

// Index i of the lattice interval [v[i], v[i + 1]] that holds t (clamped to the ends).
int interval(const double* v, int n, double t) {
    if (n < 2) return 0;
    const int i = static_cast<int>(std::upper_bound(v, v + n, t) - v) - 1;
    return std::clamp(i, 0, n - 2);
}

// The tangent of the highest terrain of column k nearer than d; -inf where there is none.
double highest_before(const ProfileView& p, int k, double d) {
    const double* first = p.distance + p.offsets[k];
    const double* last = p.distance + p.offsets[k + 1];
    const double* it = std::lower_bound(first, last, d);  // first entry at d or beyond
    if (it == first) return -INFINITY;
    return p.tangent[(it - p.distance) - 1];
}

}  // namespace

void footprint(const Grid& heights, const NodeLattice& lattice, const Camera& camera, const ProfileView& profile,
               const std::uint8_t* classes, std::uint8_t gap, const FootprintOptions& options, std::uint8_t* out) {
    const int width = camera.image_width, height = camera.image_height;
    const double p = camera.pixel_mm(), f = camera.focal_length_mm;
    const bool cylinder = camera.projection == Projection::Cylindrical;
    for (int r = 0; r < heights.rows; ++r) {
        const int i = interval(lattice.rows, lattice.nrows, r);
        const int i1 = lattice.nrows > 1 ? i + 1 : i;
        const double b = i1 > i ? (r - lattice.rows[i]) / (lattice.rows[i1] - lattice.rows[i]) : 0.0;
        for (int c = 0; c < heights.cols; ++c) {
            std::uint8_t& cell = out[static_cast<std::size_t>(r) * heights.cols + c];
            cell = footprint_outside;
            const int j = interval(lattice.cols, lattice.ncols, c);
            const int j1 = lattice.ncols > 1 ? j + 1 : j;
            const double a = j1 > j ? (c - lattice.cols[j]) / (lattice.cols[j1] - lattice.cols[j]) : 0.0;
            const auto lerp = [&](const double* v) {
                const double top = v[i * lattice.ncols + j] * (1 - a) + v[i * lattice.ncols + j1] * a;
                const double bottom = v[i1 * lattice.ncols + j] * (1 - a) + v[i1 * lattice.ncols + j1] * a;
                return top * (1 - b) + bottom * b;
            };
            const double fx = lerp(lattice.x), fy = lerp(lattice.y);
            const double d = std::hypot(fx, fy);
            const double z = heights.at(r, c);
            if (!(d > 0.0 && d <= options.reach) || std::isnan(z)) continue;
            // Angle off the axis in (-pi, pi], the column and the row scale (camera.hpp).
            double angle = std::atan2(fx, fy) - camera.azimuth;
            angle = angle - 2.0 * pi * std::floor((angle + pi) / (2.0 * pi));
            double x_film, row_scale;
            if (cylinder) {
                x_film = f * angle;
                row_scale = f / p;
            } else {
                if (!(std::cos(angle) > 1e-9)) continue;
                x_film = f * std::tan(angle);
                row_scale = f / (p * std::cos(angle));
            }
            const double col = 0.5 * width + x_film / p;
            const double tangent = (z - options.eye - options.drop_factor * d * d) / d;
            const double row = 0.5 * height - row_scale * tangent;
            if (!(col >= 0.0 && col < width && row >= 0.0 && row < height)) continue;
            const int left = std::clamp(static_cast<int>(std::floor(col - 0.5)), 0, width - 1);
            const int right = std::min(left + 1, width - 1);
            const double w = std::clamp(col - 0.5 - left, 0.0, 1.0);
            const double m_left = highest_before(profile, left, d), m_right = highest_before(profile, right, d);
            double bound = m_left;
            if (std::isinf(m_left)) bound = m_right;
            else if (!std::isinf(m_right)) bound = (1.0 - w) * m_left + w * m_right;
            const std::uint8_t pixel = classes[static_cast<std::size_t>(row) * width + static_cast<int>(col)];
            if (!(tangent >= bound) || pixel == gap) {
                cell = footprint_unseen;
                continue;
            }
            const auto* end = options.breaks.data() + options.breaks.size();
            cell = static_cast<std::uint8_t>(std::upper_bound(options.breaks.data(), end, d) - options.breaks.data() + 1);
        }
    }
}

}  // namespace perspective
