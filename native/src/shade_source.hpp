// Where the samples' brightness comes from: the hillshade's levels as given (a Pyramid), or, where
// the levels are read apart and the hillshade is computed, each level's hillshade computed at the
// nodes a read takes, by the formula hillshade() computes every node with (HillshadeModel), so the
// same values bit for bit without holding a hillshade of every level read.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "hillshade.hpp"
#include "perspective/terrain.hpp"
#include "scene.hpp"

namespace perspective::internal {

class ShadeSource {
public:
    explicit ShadeSource(const Scene& scene) : levels_(scene.shade), dem_(scene.dem), models_(scene.shade_models) {
        if (models_ != nullptr) cache_.resize(cache_size);
    }

    // A read of level k's computed hillshade inside its grid's interior: the bilinear formula over the
    // cell whose first node is (i, j), at fractions a and b (bilinear_cell). A hillshade given is read
    // where the height is (Sampler::evaluate_block).
    double cell(int k, int i, int j, double a, double b) const {
        const float p00 = node(k, i, j), p01 = node(k, i, j + 1);
        const float p10 = node(k, i + 1, j), p11 = node(k, i + 1, j + 1);
        // bilinear_cell's operations on these four nodes.
        const double top = p00 + a * (p01 - p00);
        const double bottom = p10 + a * (p11 - p10);
        return top + b * (bottom - top);
    }

    // A bilinear read of level k's hillshade anywhere (bilinear).
    double read(int k, double col, double row) const {
        if (levels_ != nullptr) return bilinear(levels_->level(k), col, row);
        const Grid& grid = dem_->level(k);
        if (col >= 0.0 && row >= 0.0 && col < grid.cols - 1.0 && row < grid.rows - 1.0) {
            const int j = static_cast<int>(col), i = static_cast<int>(row);
            return cell(k, i, j, col - j, row - i);
        }
        return bilinear_edge_of(grid.rows, grid.cols, col, row, [this, k](int i, int j) { return node(k, i, j); });
    }

private:
    // Level k's hillshade at node (i, j), from the last few thousand nodes computed (a column's samples
    // read the same cells again and again, and neighbouring cells share nodes).
    float node(int k, int i, int j) const {
        const std::uint64_t key = (static_cast<std::uint64_t>(k) << 58) | (static_cast<std::uint64_t>(i) << 29) |
                                  static_cast<std::uint64_t>(j);
        CachedNode& slot = cache_[(static_cast<std::uint32_t>(i) * 2654435761u ^ static_cast<std::uint32_t>(j) * 40503u ^
                                   static_cast<std::uint32_t>(k)) & (cache_size - 1)];
        if (slot.key != key) {
            slot.key = key;
            slot.value = models_[k].at(dem_->level(k), i, j);
        }
        return slot.value;
    }

    struct CachedNode {
        std::uint64_t key = ~std::uint64_t{0};  // no node
        float value = 0.0f;
    };
    static constexpr std::size_t cache_size = 4096;

    const Pyramid* levels_;
    const Pyramid* dem_;
    const HillshadeModel* models_;
    mutable std::vector<CachedNode> cache_;
};

}  // namespace perspective::internal
