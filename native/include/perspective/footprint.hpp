// The footprint of a view: which cells of the DEM window its picture shows.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "perspective/camera.hpp"
#include "perspective/render.hpp"
#include "perspective/terrain.hpp"

namespace perspective {

constexpr std::uint8_t footprint_unseen = 0;    // inside the field of view and the reach, but hidden
constexpr std::uint8_t footprint_outside = 255; // outside them (or nodata)

// Frame positions of every node of a window, bilinear between the nodes of a coarser
// lattice whose exact positions the caller gives (rows x cols nodes, `step` window
// nodes apart, the last row and column at the window's edge).
struct NodeLattice {
    const double* x = nullptr;   // lattice rows x cols, frame metres east
    const double* y = nullptr;   // frame metres north
    const double* rows = nullptr;  // window row of each lattice row, increasing
    const double* cols = nullptr;  // window column of each lattice column, increasing
    int nrows = 0;
    int ncols = 0;
};

// The rising skyline of each column (render.hpp's SkylineProfile): column k's entries are
// distance[k][0 .. count[k]) and tangent[k][0 .. count[k]), distances increasing. It views
// either a SkylineProfile as the render left it or the same entries concatenated.
struct ProfileView {
    std::vector<const double*> distance;  // per column, its distances, metres
    std::vector<const double*> tangent;   // per column, the tangents of their elevations
    std::vector<std::int64_t> count;      // per column, its number of entries

    // The columns of a render's profile, in place.
    static ProfileView of(const SkylineProfile& profile);
    // Column k's entries at [offsets[k], offsets[k + 1]) of `distance` and `tangent`.
    static ProfileView concatenated(const std::int64_t* offsets, const double* distance, const double* tangent,
                                    int columns);
};

// M_k(d), the tangent of the highest terrain of column k nearer than d (-inf where there is
// none): the entry before the first at d or beyond. Neighbouring cells of a window row fall in
// neighbouring columns at nearby distances, so each column keeps where its last lookup ended
// and the next gallops from there (steps 1, 2, 4, ... then a binary search in the last step):
// O(log gap) reads near the last ones, instead of a search over the column's whole profile.
// The answer is the one std::lower_bound gives, whatever the order of the lookups.
class ProfileCursor {
public:
    explicit ProfileCursor(const ProfileView& profile) : p_(profile), at_(profile.count.size(), 0) {}

    double highest_before(int k, double d);

private:
    const ProfileView& p_;
    std::vector<std::int64_t> at_;  // per column, the count of entries below the last distance looked up
};

struct FootprintOptions {
    double eye = 0.0;            // height of the eye, metres
    double drop_factor = 0.0;    // (1 - k) / 2R, or 0 without curvature
    double reach = 0.0;          // metres marched
    std::array<double, 15> breaks{};  // distance class bounds, metres
};

// Where the ray tau (ux, uy), tau >= 0 from the eye (u a unit frame direction), enters the cell
// centred at frame point (px, py): the parallelogram its window axes (cx, cy) (one column) and
// (rx, ry) (one row) span, half each way. 0 if the ray starts in it; +inf if it misses the cell, or
// the axes span nothing (a window one node wide or deep).
double entry_distance(double ux, double uy, double px, double py, double cx, double cy, double rx, double ry);

// The footprint (see view_map.py): a cell whose centre (a DEM node, at frame
// point p, map distance d = |p|, height z) projects into the image at column c
// is seen when tan(e) = (z - eye - drop d^2) / d reaches M, the tangent of the
// highest terrain in front of the cell, linear in c between the two columns k
// whose centres bracket it: M_k(x_k), the last entry of column k's rising
// skyline before x_k, where column k's ray enters the cell (entry_distance; d
// if it passes by). A cell's own ground does not hide its centre, as in
// r.viewshed and gdal_viewshed, which test a cell against the cells between it
// and the eye: on ground rising toward a centre, the terrain just before it
// reaches its tangent in the limit, so without the cell's depth a centre seen on
// a slope in plain view would turn on the interpolation between columns. A cell
// whose pixel in `classes` is `gap` is unseen (unknown).
// Writes `out` (heights' shape): distance class 1..16 seen, footprint_unseen, footprint_outside.
void footprint(const Grid& heights, const NodeLattice& lattice, const Camera& camera, const ProfileView& profile,
               const std::uint8_t* classes, std::uint8_t gap, const FootprintOptions& options, std::uint8_t* out);

}  // namespace perspective
