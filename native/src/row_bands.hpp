// Rows of an image or a DEM window shared among the cores in bands: each thread takes the next
// band as it finishes one. What a row costs varies a great deal (a sky row of the ground raster,
// a row of the footprint's window outside the view), so halves fixed in advance would leave a
// core idle while the other works through the costly rows.
#pragma once

#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace perspective::internal {

// Calls body(first, last) for the bands [b band, min(rows, (b + 1) band)) of rows [0, rows), on
// every core. make_body() is called once on each thread for the body it uses there, so a body may
// keep state between its bands (a cursor, a buffer).
template <class MakeBody>
void in_row_bands(int rows, int band, const MakeBody& make_body) {
    const int bands = (rows + band - 1) / band;
    const int threads = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, std::max(1, bands));
    std::atomic<int> next{0};
    const auto run = [&] {
        auto body = make_body();
        for (int b = next.fetch_add(1); b < bands; b = next.fetch_add(1)) body(b * band, std::min(rows, (b + 1) * band));
    };
    std::vector<std::thread> pool;
    for (int k = 1; k < threads; ++k) pool.emplace_back(run);
    run();
    for (auto& thread : pool) thread.join();
}

}  // namespace perspective::internal
