// The cost of an exact walk (cell_walk.hpp): the cells a straight path from (c0, r0) to (c1, r1) of
// level k crosses are |floor(c1') - floor(c0')| + |floor(r1') - floor(r0')| + 1, with
// c' = (c - (2^k - 1) / 2) 2^-k - origin the level's coordinates; each lattice knot between adds one.
#include "cell_walk.hpp"

namespace perspective::internal {

double CellWalk::pieces_between(const ScheduleStep& start, const ScheduleStep& end, double c0, double r0, double c1,
                                double r1) const {
    if (!(std::isfinite(c0) && std::isfinite(r0) && std::isfinite(c1) && std::isfinite(r1))) {
        return std::numeric_limits<double>::infinity();
    }
    const int k = start.level;
    const double scale = schedule_.level_scale[k], offset = schedule_.level_offset[k];
    const double oc = schedule_.origin_col[k], orow = schedule_.origin_row[k];
    return std::abs(node_floor((c1 - offset) * scale - oc) - node_floor((c0 - offset) * scale - oc)) +
           std::abs(node_floor((r1 - offset) * scale - orow) - node_floor((r0 - offset) * scale - orow)) +
           (end.knot - start.knot) + 1.0;
}

}  // namespace perspective::internal
