// Area-weighted resampling of an overview's cells onto a level's nodes (resample.hpp).
#include "perspective/resample.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace perspective {
namespace {

// The overview rows the nodes' row taps reach: [first, last].
void reached_rows(const AxisTaps& rows, std::int64_t& first, std::int64_t& last) {
    first = std::numeric_limits<std::int64_t>::max();
    last = std::numeric_limits<std::int64_t>::min();
    const std::size_t n = static_cast<std::size_t>(rows.count) * rows.taps;
    for (std::size_t k = 0; k < n; ++k) {
        first = std::min(first, rows.index[k]);
        last = std::max(last, rows.index[k]);
    }
}

// The column pass over overview rows [first, last]: num and den (rows x columns.count), the sums of
// value x length and of length where the value is known, over each node's column taps, in tap order.
void column_pass(const float* values, int value_cols, std::int64_t first, std::int64_t last, const AxisTaps& columns,
                 std::vector<float>& num, std::vector<float>& den) {
    const int cols = columns.count;
    const std::size_t rows = static_cast<std::size_t>(last - first + 1);
    num.assign(rows * cols, 0.0f);
    den.assign(rows * cols, 0.0f);
    for (std::size_t r = 0; r < rows; ++r) {
        const float* line = values + static_cast<std::size_t>(first + static_cast<std::int64_t>(r)) * value_cols;
        float* n = num.data() + r * cols;
        float* d = den.data() + r * cols;
        for (int j = 0; j < cols; ++j) {
            const std::int64_t* index = columns.index + static_cast<std::size_t>(j) * columns.taps;
            const float* length = columns.length + static_cast<std::size_t>(j) * columns.taps;
            float sum = 0.0f;
            float weight = 0.0f;
            for (int t = 0; t < columns.taps; ++t) {
                const float v = line[index[t]];
                const bool known = std::isfinite(v);
                const float term = (known ? v : 0.0f) * length[t];
                const float part = (known ? 1.0f : 0.0f) * length[t];
                sum = t == 0 ? term : sum + term;
                weight = t == 0 ? part : weight + part;
            }
            n[j] = sum;
            d[j] = weight;
        }
    }
}

}  // namespace

void resample_by_area(const float* values, int value_rows, int value_cols, const AxisTaps& rows,
                      const AxisTaps& columns, float* out, std::ptrdiff_t out_stride) {
    (void)value_rows;  // the caller's taps lie within it
    if (rows.count <= 0 || columns.count <= 0 || rows.taps <= 0 || columns.taps <= 0) return;
    std::int64_t first = 0;
    std::int64_t last = 0;
    reached_rows(rows, first, last);
    std::vector<float> num, den;
    column_pass(values, value_cols, first, last, columns, num, den);
    const int cols = columns.count;
    for (int i = 0; i < rows.count; ++i) {
        const std::int64_t* index = rows.index + static_cast<std::size_t>(i) * rows.taps;
        const float* length = rows.length + static_cast<std::size_t>(i) * rows.taps;
        float* line = out + i * out_stride;
        for (int j = 0; j < cols; ++j) {
            float total = 0.0f;
            float weight = 0.0f;
            for (int s = 0; s < rows.taps; ++s) {
                const std::size_t at = static_cast<std::size_t>(index[s] - first) * cols + j;
                const float term = num[at] * length[s];
                const float part = den[at] * length[s];
                total = s == 0 ? term : total + term;
                weight = s == 0 ? part : weight + part;
            }
            line[j] = weight > 0.0f ? total / weight : std::numeric_limits<float>::quiet_NaN();
        }
    }
}

}  // namespace perspective
