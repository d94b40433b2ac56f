// resample.hpp: nodes of an overview's cells weighted by area, by hand; nodata left out; a node with no
// height NaN; a node the same computed alone or with others.
#include <cmath>
#include <cstdint>
#include <vector>

#include "perspective/resample.hpp"
#include "check.hpp"

using perspective::AxisTaps;
using perspective::resample_by_area;

namespace {

// The overview's 3 x 3 cells, row-major.
const std::vector<float> cells{1.0f, 2.0f, 3.0f,
                               4.0f, 5.0f, 6.0f,
                               7.0f, 8.0f, 9.0f};

// The one node of the first two tests, from 3 x 3 `values`: over rows 0 and 1 (lengths 1 and 0.5) and
// columns 1 and 2 (lengths 0.25 and 1).
float one_node(const std::vector<float>& values) {
    const std::vector<std::int64_t> row_index{0, 1}, col_index{1, 2};
    const std::vector<float> row_length{1.0f, 0.5f}, col_length{0.25f, 1.0f};
    const AxisTaps rows{row_index.data(), row_length.data(), 1, 2};
    const AxisTaps columns{col_index.data(), col_length.data(), 1, 2};
    float out = 0.0f;
    resample_by_area(values.data(), 3, 3, rows, columns, &out, 1);
    return out;
}

}  // namespace

// One node over rows 0 and 1 (lengths 1 and 0.5) and columns 1 and 2 (lengths 0.25 and 1):
//   num(row 0) = 2 * 0.25 + 3 * 1 = 3.5,  num(row 1) = 5 * 0.25 + 6 * 1 = 7.25,  den = 1.25 each,
//   node = (3.5 * 1 + 7.25 * 0.5) / (1.25 * 1 + 1.25 * 0.5) = 7.125 / 1.875 = 3.8.
TEST(resample_one_node_by_area) {
    CHECK_NEAR(one_node(cells), 3.8, 1e-6);
}

// Cell 6 nodata: row 1's num = 5 * 0.25 = 1.25 over den 0.25, so
//   node = (3.5 * 1 + 1.25 * 0.5) / (1.25 * 1 + 0.25 * 0.5) = 4.125 / 1.375 = 3.
TEST(resample_leaves_nodata_out) {
    std::vector<float> holed = cells;
    holed[5] = NAN;
    CHECK_NEAR(one_node(holed), 3.0, 1e-6);
    CHECK(std::isnan(one_node(std::vector<float>(9, NAN))));
}

// Two by two nodes, each over a 2 x 2 block with its own lengths, into a wider output (stride 3); the
// node (1, 1) computed alone is the same float.
TEST(resample_nodes_alike_whichever_are_computed_with_them) {
    const std::vector<std::int64_t> row_index{0, 1, 1, 2}, col_index{0, 1, 1, 2};
    const std::vector<float> row_length{0.7f, 0.3f, 0.4f, 0.9f}, col_length{0.6f, 0.8f, 0.2f, 1.0f};
    const AxisTaps rows{row_index.data(), row_length.data(), 2, 2};
    const AxisTaps columns{col_index.data(), col_length.data(), 2, 2};
    std::vector<float> out(6, -1.0f);
    resample_by_area(cells.data(), 3, 3, rows, columns, out.data(), 3);
    CHECK(out[2] == -1.0f && out[5] == -1.0f);  // the stride's gap is left alone
    // node (1, 1): rows 1, 2 (0.4, 0.9), columns 1, 2 (0.2, 1.0)
    const double row1 = (5.0 * 0.2 + 6.0 * 1.0), row2 = (8.0 * 0.2 + 9.0 * 1.0);
    CHECK_NEAR(out[4], (row1 * 0.4 + row2 * 0.9) / (1.2 * 0.4 + 1.2 * 0.9), 1e-5);
    const AxisTaps row_alone{row_index.data() + 2, row_length.data() + 2, 1, 2};
    const AxisTaps col_alone{col_index.data() + 2, col_length.data() + 2, 1, 2};
    float alone = 0.0f;
    resample_by_area(cells.data(), 3, 3, row_alone, col_alone, &alone, 1);
    CHECK(alone == out[4]);
}
