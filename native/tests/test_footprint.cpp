// footprint.hpp: ProfileCursor's lookups of M_k(d), the last entry of column k's rising
// skyline before distance d, in any order, against the entries written out by hand; and
// entry_depth, where a line through a cell's centre leaves it, against hand-computed cells.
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

TEST(entry_depth_is_where_a_line_through_the_centre_leaves_the_cell) {
    using perspective::entry_depth;
    // A 30 m square cell, north up: its column axis points east, its row axis south.
    CHECK_NEAR(entry_depth(1.0, 0.0, 30.0, 0.0, 0.0, -30.0), 15.0, 1e-12);   // across a side: half the cell
    CHECK_NEAR(entry_depth(0.0, -1.0, 30.0, 0.0, 0.0, -30.0), 15.0, 1e-12);
    const double r = std::sqrt(0.5);
    CHECK_NEAR(entry_depth(r, r, 30.0, 0.0, 0.0, -30.0), 15.0 * std::sqrt(2.0), 1e-12);  // to a corner
    // A 20 x 40 m cell turned by 30 degrees, along its long axis: half of 40 m.
    const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
    CHECK_NEAR(entry_depth(-s, c, 20.0 * c, 20.0 * s, 40.0 * -s, 40.0 * c), 20.0, 1e-12);
    // Axes spanning nothing (a window one node wide) leave the centre at once.
    CHECK_NEAR(entry_depth(1.0, 0.0, 0.0, 0.0, 0.0, -30.0), 0.0, 0.0);
}
