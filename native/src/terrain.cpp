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
template <Reduce R>
void halve(const Grid& below, const Grid& above, float* out) {
    const int pairs = below.cols / 2;
    const int last = below.cols - 1;
    for (int i = 0; i < above.rows; ++i) {
        const float* upper = below.data + static_cast<std::size_t>(2 * i) * below.cols;
        const float* lower = below.data + static_cast<std::size_t>(std::min(2 * i + 1, below.rows - 1)) * below.cols;
        float* line = out + static_cast<std::size_t>(i) * above.cols;
        for (int j = 0; j < pairs; ++j) line[j] = combine<R>(upper[2 * j], upper[2 * j + 1], lower[2 * j], lower[2 * j + 1]);
        if (pairs < above.cols) line[pairs] = combine<R>(upper[last], upper[last], lower[last], lower[last]);
    }
}

}  // namespace

Pyramid::Pyramid(const Grid& base, Reduce reduce, int max_levels) {
    grids_.push_back(base);
    storage_.reserve(std::max(0, max_levels - 1));
    while (levels() < max_levels) {
        const Grid& below = grids_.back();
        if (below.rows < 4 || below.cols < 4) break;
        Grid next;
        next.rows = (below.rows + 1) / 2;
        next.cols = (below.cols + 1) / 2;
        storage_.emplace_back(static_cast<std::size_t>(next.rows) * next.cols);
        std::vector<float>& values = storage_.back();
        if (reduce == Reduce::Mean) {
            halve<Reduce::Mean>(below, next, values.data());
        } else {
            halve<Reduce::Max>(below, next, values.data());
        }
        next.data = values.data();
        grids_.push_back(next);
    }
}

Pyramid::Pyramid(const Grid& base, float nodata_height, int max_levels) {
    grids_.push_back(base);
    if (max_levels < 2 || base.rows < 4 || base.cols < 4) return;
    // Level 1 from base, its nodata counted as nodata_height (as halve<Reduce::Max> over the filled copy);
    // the levels above from level 1, which has no nodata, as usual.
    Grid next;
    next.rows = (base.rows + 1) / 2;
    next.cols = (base.cols + 1) / 2;
    std::vector<float> values(static_cast<std::size_t>(next.rows) * next.cols);
    const int pairs = base.cols / 2;
    const int last = base.cols - 1;
    for (int i = 0; i < next.rows; ++i) {
        const float* upper = base.data + static_cast<std::size_t>(2 * i) * base.cols;
        const float* lower = base.data + static_cast<std::size_t>(std::min(2 * i + 1, base.rows - 1)) * base.cols;
        float* line = values.data() + static_cast<std::size_t>(i) * next.cols;
        for (int j = 0; j < pairs; ++j) {
            line[j] = max_filled(upper[2 * j], upper[2 * j + 1], lower[2 * j], lower[2 * j + 1], nodata_height);
        }
        if (pairs < next.cols) line[pairs] = max_filled(upper[last], upper[last], lower[last], lower[last], nodata_height);
    }
    next.data = values.data();
    Pyramid above(next, Reduce::Max, max_levels - 1);
    storage_.push_back(std::move(values));  // moving a vector keeps its buffer, so next.data stays valid
    for (int k = 0; k < above.levels(); ++k) grids_.push_back(above.grids_[k]);
    for (auto& level : above.storage_) storage_.push_back(std::move(level));
}

Pyramid::Pyramid(const std::vector<Grid>& levels, const std::vector<int>& origin_cols,
                 const std::vector<int>& origin_rows)
    : grids_(levels), origin_cols_(origin_cols), origin_rows_(origin_rows) {
    origin_cols_.resize(grids_.size(), 0);
    origin_rows_.resize(grids_.size(), 0);
}

}  // namespace perspective
