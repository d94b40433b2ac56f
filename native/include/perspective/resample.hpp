// Area-weighted resampling of an overview's cells onto a level's nodes.
#pragma once

#include <cstddef>
#include <cstdint>

namespace perspective {

// The taps of one axis: for each of `count` nodes, `taps` overview cells (their indices into the rows, or
// the columns, of the values given) and the length of each that the node covers, in overview cells.
struct AxisTaps {
    const std::int64_t* index = nullptr;  // count x taps, row-major: the cells, in the order they are summed
    const float* length = nullptr;        // count x taps: the weight of each
    int count = 0;                        // nodes
    int taps = 0;                         // cells a node sums
};

// Each node (i, j) of a rows.count x columns.count level, as GDAL's average resampling defines it: the mean
// of the overview `values` (value_rows x value_cols, row-major; NaN or infinite where nodata) under it,
// each weighted by the area it shares with the node (row length times column length), nodata left out:
//   num[r][j] = sum_t v(r, c_jt) w_jt,  den[r][j] = sum_t [v(r, c_jt) finite] w_jt   (columns first),
//   node(i, j) = sum_s num[r_is][j] u_is / sum_s den[r_is][j] u_is,  NaN where that weight is 0,
// in float32, each sum in tap order, as the level's type (a node sums two to nine terms). A node's value
// depends on its taps alone, so it is the same whichever nodes are computed with it.
// `out` receives the level's nodes, `out_stride` floats apart from row to row.
void resample_by_area(const float* values, int value_rows, int value_cols, const AxisTaps& rows,
                      const AxisTaps& columns, float* out, std::ptrdiff_t out_stride);

}  // namespace perspective
