// Levels of detail of a raster.
#include "perspective/terrain.hpp"

#include <algorithm>
#include <limits>

namespace perspective {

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
        for (int i = 0; i < next.rows; ++i) {
            for (int j = 0; j < next.cols; ++j) {
                const int i1 = std::min(2 * i + 1, below.rows - 1);
                const int j1 = std::min(2 * j + 1, below.cols - 1);
                const float a = below.at(2 * i, 2 * j), b = below.at(2 * i, j1);
                const float c = below.at(i1, 2 * j), d = below.at(i1, j1);
                float v;
                if (reduce == Reduce::Mean) {
                    v = 0.25f * (a + b + c + d);  // NaN when any is NaN
                } else {
                    v = -std::numeric_limits<float>::infinity();
                    for (float x : {a, b, c, d}) {
                        if (x > v) v = x;  // comparisons with NaN are false: nodata is skipped
                    }
                }
                values[static_cast<std::size_t>(i) * next.cols + j] = v;
            }
        }
        next.data = values.data();
        grids_.push_back(next);
    }
}

}  // namespace perspective
