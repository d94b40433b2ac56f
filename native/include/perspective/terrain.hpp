// Non-owning views of rasters and the bilinear reads the renderer makes of them.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace perspective {

// A row-major float raster. NaN marks nodata. Node (row i, column j) is the
// centre of cell (i, j) and sits at continuous coordinates (col = j, row = i).
struct Grid {
    const float* data = nullptr;  // rows * cols values, row-major
    int rows = 0;                 // number of rows
    int cols = 0;                 // number of columns

    float at(int row, int col) const { return data[static_cast<std::size_t>(row) * cols + col]; }
};

// Bilinear interpolation of the four nodes around (col, row), as in the paper's
// figure 3: each node weighs in proportion to the opposite sub-rectangle's area.
//   z = (1-a)(1-b) z00 + a(1-b) z01 + (1-a) b z10 + a b z11,  a = col - j, b = row - i.
// Points within half a cell outside the outer nodes read the edge (the raster
// covers its whole pixel extent). Returns NaN outside, or when a node is nodata.
// In double precision: a float32 result would round heights to a few millimetres.
// bilinear_edge over a rows x cols lattice whose node (i, j) is node(i, j).
template <class Node>
double bilinear_edge_of(int rows, int cols, double col, double row, const Node& node) {
    if (!(col >= -0.5 && row >= -0.5 && col <= cols - 0.5 && row <= rows - 0.5)) {
        return NAN;
    }
    const double c = std::clamp(col, 0.0, cols - 1.0);  // not fmin/fmax: those are library calls
    const double r = std::clamp(row, 0.0, rows - 1.0);
    int j = static_cast<int>(c);
    int i = static_cast<int>(r);
    if (j > cols - 2) j = cols > 1 ? cols - 2 : 0;
    if (i > rows - 2) i = rows > 1 ? rows - 2 : 0;
    const double a = c - j;
    const double b = r - i;
    const int j1 = cols > 1 ? j + 1 : j;
    const int i1 = rows > 1 ? i + 1 : i;
    const double z00 = node(i, j);
    const double z01 = node(i, j1);
    const double z10 = node(i1, j);
    const double z11 = node(i1, j1);
    return (1 - a) * (1 - b) * z00 + a * (1 - b) * z01 + (1 - a) * b * z10 + a * b * z11;
}

inline double bilinear_edge(const Grid& grid, double col, double row) {
    return bilinear_edge_of(grid.rows, grid.cols, col, row, [&grid](int i, int j) { return grid.at(i, j); });
}

// The bilinear formula over the cell whose first node is p[0] (the others p[1],
// p[cols], p[cols + 1]) at fractions a (along the row) and b (down the column).
inline double bilinear_cell(const float* p, int cols, double a, double b) {
    const double top = p[0] + a * (p[1] - p[0]);
    const double bottom = p[cols] + a * (p[cols + 1] - p[cols]);
    return top + b * (bottom - top);
}

// The bilinear formula for a point of the interior: 0 <= col < cols - 1 and
// 0 <= row < rows - 1, which the caller has checked.
inline double bilinear_inside(const Grid& grid, double col, double row) {
    const int j = static_cast<int>(col);
    const int i = static_cast<int>(row);
    return bilinear_cell(grid.data + static_cast<std::size_t>(i) * grid.cols + j, grid.cols, col - j, row - i);
}

// bilinear_edge, with a fast path for the interior, where the ray spends its time.
inline double bilinear(const Grid& grid, double col, double row) {
    if (col >= 0.0 && row >= 0.0 && col < grid.cols - 1.0 && row < grid.rows - 1.0) {
        return bilinear_inside(grid, col, row);
    }
    return bilinear_edge(grid, col, row);
}

// Where the observer frame lies on the DEM: a regular lattice over the frame
// (x east, y north, metres from the observer) holding, at each lattice point,
// the DEM's continuous (col, row). Between lattice points the position is
// bilinear, which for a lattice step L errs by about L^2 / (8 R) metres against
// the exact map projection (R the earth's radius): under a millimetre at 250 m.
struct FrameMap {
    const double* col = nullptr;  // ny * nx DEM columns, row-major, y growing with the row index
    const double* row = nullptr;  // ny * nx DEM rows
    int nx = 0;                   // lattice points along x
    int ny = 0;                   // lattice points along y
    double x0 = 0.0;              // frame x of lattice point (0, 0), metres
    double y0 = 0.0;              // frame y of lattice point (0, 0), metres
    double step = 1.0;            // lattice spacing, metres

    // DEM (col, row) of frame point (x, y); false outside the lattice.
    bool locate(double x, double y, double& col_out, double& row_out) const {
        const double gx = (x - x0) / step;
        const double gy = (y - y0) / step;
        if (!(gx >= 0.0 && gy >= 0.0 && gx <= nx - 1.0 && gy <= ny - 1.0)) return false;
        int j = static_cast<int>(gx);
        int i = static_cast<int>(gy);
        if (j > nx - 2) j = nx - 2;
        if (i > ny - 2) i = ny - 2;
        const double a = gx - j;
        const double b = gy - i;
        const std::size_t k = static_cast<std::size_t>(i) * nx + j;
        const double w00 = (1 - a) * (1 - b), w01 = a * (1 - b), w10 = (1 - a) * b, w11 = a * b;
        col_out = w00 * col[k] + w01 * col[k + 1] + w10 * col[k + nx] + w11 * col[k + nx + 1];
        row_out = w00 * row[k] + w01 * row[k + 1] + w10 * row[k + nx] + w11 * row[k + nx + 1];
        return std::isfinite(col_out) && std::isfinite(row_out);
    }
};

// How a pyramid level combines the 2 x 2 nodes below it.
enum class Reduce {
    Mean,  // their mean; nodata when any of them is nodata, so no terrain is invented
    Max,   // their highest value, ignoring nodata; -inf when all are nodata
};

// Levels of detail of a raster: level k + 1 has half the rows and columns of
// level k, each node combining a 2 x 2 block below it. Level k's node (i, j)
// stands at level-0 coordinates (j 2^k + (2^k - 1) / 2, i 2^k + (2^k - 1) / 2),
// the centre of the 2^k x 2^k block of level-0 nodes it covers.
class Pyramid {
public:
    Pyramid() = default;
    // Builds levels from `base` (held by reference as level 0) until a level
    // would have fewer than 2 rows or columns, or `max_levels` are built.
    Pyramid(const Grid& base, Reduce reduce, int max_levels);
    // Max levels in which a nodata (NaN) node of `base` counts as `nodata_height`: the levels above
    // `base` are those of a copy of it with its nodata filled so, without the copy. Level 0 is `base`
    // itself, nodata and all, so a reader of level 0 makes the same substitution.
    Pyramid(const Grid& base, float nodata_height, int max_levels);
    // Holds given levels (by reference): level k's grid covers the nodes of the full
    // level k from node (origin_rows[k], origin_cols[k]) on, so its node (i, j) stands at
    // level-0 coordinates ((j + origin_cols[k]) 2^k + (2^k - 1) / 2, (i + origin_rows[k]) 2^k + (2^k - 1) / 2).
    // Each level may cover only the part of the frame where it is read.
    Pyramid(const std::vector<Grid>& levels, const std::vector<int>& origin_cols, const std::vector<int>& origin_rows);
    Pyramid(const Pyramid&) = delete;
    Pyramid& operator=(const Pyramid&) = delete;
    Pyramid(Pyramid&&) = default;
    Pyramid& operator=(Pyramid&&) = default;

    int levels() const { return static_cast<int>(grids_.size()); }
    const Grid& level(int k) const { return grids_[k]; }
    // Node offsets of level k's grid within the full level k (0 for a pyramid built from one base).
    int origin_col(int k) const { return origin_cols_.empty() ? 0 : origin_cols_[k]; }
    int origin_row(int k) const { return origin_rows_.empty() ? 0 : origin_rows_[k]; }

private:
    // Levels from `base` as the constructors describe, nodata in the base counting as
    // `nodata_height` in max levels where that is not NaN.
    void build(const Grid& base, Reduce reduce, int max_levels, float nodata_height);

    std::vector<std::vector<float>> storage_;
    std::vector<Grid> grids_;
    std::vector<int> origin_cols_;  // empty for a built pyramid
    std::vector<int> origin_rows_;
};

}  // namespace perspective
