// Levels of detail of a raster.
#include "perspective/terrain.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace perspective {
namespace {

// One node of the level above from four below: their mean (NaN when any is
// NaN), or their maximum (skipping NaN, as comparisons with NaN are false).
template <Reduce R>
float combine(float a, float b, float c, float d) {
    if constexpr (R == Reduce::Mean) {
        return 0.25f * (a + b + c + d);
    } else {
        float v = -std::numeric_limits<float>::infinity();
        for (float x : {a, b, c, d}) {
            if (x > v) v = x;
        }
        return v;
    }
}

// The maximum of four nodes, a nodata (NaN) one counting as `nodata_height`; an infinite height
// stays what it is, as the sampler reads it.
inline float max_filled(float a, float b, float c, float d, float nodata_height) {
    float v = -std::numeric_limits<float>::infinity();
    for (float x : {a, b, c, d}) {
        if (std::isnan(x)) x = nodata_height;
        if (x > v) v = x;
    }
    return v;
}

// Writes level `above` from level `below`: node (i, j) combines nodes 2i, 2i + 1
// by 2j, 2j + 1 below, the last row or column repeated where `below` has an odd count.
template <class Combine>
void halve(const Grid& below, const Grid& above, float* out, const Combine& combine) {
    const int pairs = below.cols / 2;
    const int last = below.cols - 1;
    for (int i = 0; i < above.rows; ++i) {
        const float* upper = below.data + static_cast<std::size_t>(2 * i) * below.cols;
        const float* lower = below.data + static_cast<std::size_t>(std::min(2 * i + 1, below.rows - 1)) * below.cols;
        float* line = out + static_cast<std::size_t>(i) * above.cols;
        for (int j = 0; j < pairs; ++j) line[j] = combine(upper[2 * j], upper[2 * j + 1], lower[2 * j], lower[2 * j + 1]);
        if (pairs < above.cols) line[pairs] = combine(upper[last], upper[last], lower[last], lower[last]);
    }
}

}  // namespace

Pyramid::Pyramid(const Grid& base, Reduce reduce, int max_levels) { build(base, reduce, max_levels, NAN); }

Pyramid::Pyramid(const Grid& base, float nodata_height, int max_levels) {
    build(base, Reduce::Max, max_levels, nodata_height);
}

void Pyramid::build(const Grid& base, Reduce reduce, int max_levels, float nodata_height) {
    grids_.push_back(base);
    storage_.reserve(std::max(0, max_levels - 1));
    while (levels() < max_levels) {
        const Grid& below = grids_.back();
        if (below.rows < 4 || below.cols < 4) break;
        Grid next;
        next.rows = (below.rows + 1) / 2;
        next.cols = (below.cols + 1) / 2;
        storage_.emplace_back(static_cast<std::size_t>(next.rows) * next.cols);
        float* values = storage_.back().data();
        if (reduce == Reduce::Mean) {
            halve(below, next, values, combine<Reduce::Mean>);
        } else if (levels() == 1 && !std::isnan(nodata_height)) {  // only the base holds nodata
            halve(below, next, values, [nodata_height](float a, float b, float c, float d) {
                return max_filled(a, b, c, d, nodata_height);
            });
        } else {
            halve(below, next, values, combine<Reduce::Max>);
        }
        next.data = values;
        grids_.push_back(next);
    }
}

Pyramid::Pyramid(const std::vector<Grid>& levels, const std::vector<int>& origin_cols,
                 const std::vector<int>& origin_rows)
    : grids_(levels), origin_cols_(origin_cols), origin_rows_(origin_rows) {
    origin_cols_.resize(grids_.size(), 0);
    origin_rows_.resize(grids_.size(), 0);
}

}  // namespace perspective
