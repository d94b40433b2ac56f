// footprint.hpp: ProfileCursor's lookups of M_k(d), the last entry of column k's rising
// skyline before distance d, in any order, against the entries written out by hand; and
// entry_distance, where a ray from the eye enters a cell, against hand-computed cells and a
// walk along the rays through a sheared one.
#include <cmath>
#include <cstdint>
#include <vector>

#include "check.hpp"
#include "perspective/footprint.hpp"

using perspective::ProfileCursor;
using perspective::ProfileView;

namespace {

// Column 0 rises at 1, 2, 4, 8 ... 512 m (tangent -1 + i / 100 at the i-th); column 1 has no
// entry; column 2 one, at 10 m.
struct Profile {
    std::vector<std::int64_t> offsets{0, 10, 10, 11};
    std::vector<double> distance, tangent;
    Profile() {
        for (int i = 0; i < 10; ++i) {
            distance.push_back(std::ldexp(1.0, i));
            tangent.push_back(-1.0 + i / 100.0);
        }
        distance.push_back(10.0);
        tangent.push_back(0.5);
    }
    ProfileView view() const { return ProfileView::concatenated(offsets.data(), distance.data(), tangent.data(), 3); }
};

}  // namespace

TEST(profile_cursor_gives_the_entry_before_the_distance_in_any_order) {
    const Profile profile;
    const ProfileView view = profile.view();
    ProfileCursor cursor(view);
    // (d, expected tangent): before the first entry there is none; at an entry's own distance
    // the entry before it counts (terrain strictly nearer); forward and backward jumps of every size.
    const double none = -INFINITY;
    const double cases[][2] = {{0.5, none}, {1.0, none}, {1.5, -1.0}, {300.0, -0.92}, {512.0, -0.92},
                               {513.0, -0.91}, {3.0, -0.99}, {1e9, -0.91}, {2.0, -1.0}, {2.5, -0.99},
                               {64.0, -0.95}, {64.5, -0.94}, {0.0, none}, {100.0, -0.94}};
    for (const auto& c : cases) {
        const double got = cursor.highest_before(0, c[0]);
        if (std::isinf(c[1])) CHECK(std::isinf(got) && got < 0);
        else CHECK_NEAR(got, c[1], 1e-15);
    }
    CHECK(std::isinf(cursor.highest_before(1, 5.0)));
    CHECK(std::isinf(cursor.highest_before(2, 10.0)));
    CHECK_NEAR(cursor.highest_before(2, 10.5), 0.5, 0.0);
    CHECK(std::isinf(cursor.highest_before(2, 9.0)));
}

TEST(entry_distance_is_where_a_ray_enters_the_cell) {
    using perspective::entry_distance;
    // A 30 m square cell, north up, centred 100 m north: its column axis points east, its row axis south.
    const double inf = INFINITY;
    CHECK_NEAR(entry_distance(0.0, 1.0, 0.0, 100.0, 30.0, 0.0, 0.0, -30.0), 85.0, 1e-12);  // through its south side
    // Toward (10, 100): in through the south side at x = 8.5, 85.42 m out.
    const double n = std::hypot(10.0, 100.0);
    CHECK_NEAR(entry_distance(10.0 / n, 100.0 / n, 0.0, 100.0, 30.0, 0.0, 0.0, -30.0), std::hypot(8.5, 85.0), 1e-9);
    // Toward (40, 100): x runs 34 to 46 across the cell's rows, east of it.
    const double m = std::hypot(40.0, 100.0);
    CHECK(std::isinf(entry_distance(40.0 / m, 100.0 / m, 0.0, 100.0, 30.0, 0.0, 0.0, -30.0)));
    CHECK(std::isinf(entry_distance(0.0, -1.0, 0.0, 100.0, 30.0, 0.0, 0.0, -30.0)));  // away from it
    CHECK_NEAR(entry_distance(0.0, 1.0, 0.0, 10.0, 30.0, 0.0, 0.0, -30.0), 0.0, 0.0);  // the eye's own cell
    CHECK(entry_distance(1.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, -30.0) == inf);          // axes spanning nothing
    // A sheared cell (axes (20, 5) and (8, -45)) 500 m out, against a walk along each ray in 1 mm
    // steps, a point inside when its cell coordinates (the axes' inverse) are within 1/2.
    const double cx = 20.0, cy = 5.0, rx = 8.0, ry = -45.0, px = 300.0, py = 400.0;
    const double det = cx * ry - rx * cy;
    const auto inside = [&](double x, double y) {
        const double s = ((x - px) * ry - rx * (y - py)) / det, t = (cx * (y - py) - (x - px) * cy) / det;
        return std::abs(s) <= 0.5 && std::abs(t) <= 0.5;
    };
    int crossing = 0;
    for (double angle = 30.0; angle <= 45.0; angle += 0.25) {
        const double ux = std::sin(angle * std::acos(-1.0) / 180.0), uy = std::cos(angle * std::acos(-1.0) / 180.0);
        double walked = inf;
        for (double tau = 400.0; tau < 600.0; tau += 0.001) {
            if (inside(tau * ux, tau * uy)) {
                walked = tau;
                break;
            }
        }
        const double got = entry_distance(ux, uy, px, py, cx, cy, rx, ry);
        if (std::isinf(walked)) {
            CHECK(std::isinf(got));
        } else {
            ++crossing;
            CHECK_NEAR(got, walked, 0.0011);
        }
    }
    CHECK(crossing >= 3);
}
