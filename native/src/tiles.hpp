// Tiles: a worker renders a task's columns into column-major planes (a column's rows contiguous
// while it renders), then writes them into the row-major outputs: element (row r, tile column k)
// goes to out[r W + column_k], by 16 x 16 byte and 4 x 4 float blocks transposed in registers
// (transpose.hpp) where the tile is a run of adjacent columns.
#pragma once

#include <cstdint>
#include <vector>

#include "perspective/render.hpp"

namespace perspective::internal {

constexpr int columns_per_task = 32;  // columns a worker renders before writing them out

// Output planes for one task's columns, each columns_per_task x image_height, column-major; empty
// when that output is not wanted. The mask is 0 exactly where the classes are gap_class, so with the
// classes it is written from them and has no plane of its own.
struct Tile {
    Tile(const Outputs& outputs, int rows);

    std::vector<std::uint8_t> view;
    std::vector<float> distance;
    std::vector<std::uint8_t> classes;
    std::vector<std::uint8_t> mask;
    std::vector<int> columns;  // image column of each tile column
};

// Copies the tile into the row-major outputs: a full tile of adjacent columns in square blocks
// transposed in registers, the rest (a last, narrower tile, or interleaved columns) an element at a
// time; the mask from the classes where it has no plane.
void write_tile(const Tile& tile, const Camera& camera, const Outputs& outputs);

// The image columns of task `task` out of `tasks`: a run of columns_per_task neighbours, or every
// tasks-th column.
std::vector<int> task_columns(int task, int tasks, int width, ColumnOrder order);

}  // namespace perspective::internal
