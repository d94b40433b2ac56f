// The tile write-out (tiles.hpp).
#include "tiles.hpp"

#include <algorithm>
#include <cstddef>

#include "transpose.hpp"

namespace perspective::internal {
namespace {

constexpr std::size_t cache_line = 64;  // bytes

// Copies one tile plane into the output `out`. With `marks` (byte planes only), the mask of the
// plane's gap_class elements is written there too.
template <typename T>
void write_plane(const Tile& owner, const std::vector<T>& tile, const Camera& camera, T* out,
                 std::uint8_t* marks = nullptr) {
    if (tile.empty()) return;
    const int rows = camera.image_height;
    const std::size_t width = camera.image_width;
    const int n = static_cast<int>(owner.columns.size());
    const bool adjacent = n == columns_per_task && owner.columns.back() - owner.columns.front() == n - 1;
    constexpr int block = sizeof(T) == 1 ? 16 : 4;
    static_assert(columns_per_task % block == 0, "a tile holds whole blocks");
    int r = 0;
    if (adjacent) {
        T* const corner = out + owner.columns.front();
        // Floats stream past the caches (the outputs are not read again in the render) where the
        // tile's part of every row is whole cache lines: streaming part of a line costs more.
        const bool stream = sizeof(T) == 4 && reinterpret_cast<std::uintptr_t>(corner) % cache_line == 0 &&
                            width * sizeof(T) % cache_line == 0 && columns_per_task * sizeof(T) % cache_line == 0;
        for (; r + block <= rows; r += block) {
            if constexpr (sizeof(T) == 1) {
                // The tile's piece of each row is part of a cache line, which the store must first read
                // (the floats stream instead): ask for the next block's lines ahead, as the hardware
                // prefetchers do not follow rows this far apart.
                if (r + 2 * block <= rows) {
                    for (int q = 0; q < block; ++q) {
                        T* const ahead = corner + (r + block + q) * width;
                        __builtin_prefetch(ahead, 1);
                        if (marks) __builtin_prefetch(marks + (ahead - out), 1);
                    }
                }
            }
            for (int k = 0; k < columns_per_task; k += block) {
                const T* source = tile.data() + static_cast<std::size_t>(k) * rows + r;
                T* target = corner + r * width + k;
                if constexpr (sizeof(T) == 1) {
                    transpose_16x16(source, rows, target, width, marks ? marks + (target - out) : nullptr, gap_class);
                } else {
                    transpose_4x4(source, rows, target, width, stream);
                }
            }
        }
    }
    for (; r < rows; ++r) {
        T* line = out + r * width;
        for (int k = 0; k < n; ++k) line[owner.columns[k]] = tile[static_cast<std::size_t>(k) * rows + r];
        if (marks) {
            std::uint8_t* mark_line = marks + r * width;
            for (int k = 0; k < n; ++k) mark_line[owner.columns[k]] = line[owner.columns[k]] == gap_class ? 0 : 255;
        }
    }
}

}  // namespace

Tile::Tile(const Outputs& outputs, int rows) {
    const std::size_t size = static_cast<std::size_t>(columns_per_task) * rows;
    if (outputs.view) view.resize(size);
    if (outputs.distance) distance.resize(size);
    if (outputs.classes) classes.resize(size);
    if (outputs.mask && !outputs.classes) mask.resize(size);
}

void write_tile(const Tile& tile, const Camera& camera, const Outputs& outputs) {
    write_plane(tile, tile.view, camera, outputs.view);
    write_plane(tile, tile.distance, camera, outputs.distance);
    const bool marks = !tile.classes.empty() && tile.mask.empty();
    write_plane(tile, tile.classes, camera, outputs.classes, marks ? outputs.mask : nullptr);
    write_plane(tile, tile.mask, camera, outputs.mask);
    store_fence();
}

std::vector<int> task_columns(int task, int tasks, int width, ColumnOrder order) {
    std::vector<int> columns;
    if (order == ColumnOrder::Adjacent) {
        for (int c = task * columns_per_task; c < std::min(width, (task + 1) * columns_per_task); ++c) {
            columns.push_back(c);
        }
    } else {
        for (int c = task; c < width; c += tasks) columns.push_back(c);
    }
    return columns;
}

}  // namespace perspective::internal
