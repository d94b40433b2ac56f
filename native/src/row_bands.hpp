// Rows of an image or a DEM window shared among the cores in bands: each thread takes the next
// band as it finishes one. What a row costs varies a great deal (a sky row of the ground raster,
// a row of the footprint's window outside the view), so halves fixed in advance would leave a
// core idle while the other works through the costly rows.
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace perspective::internal {

// Calls body(first, last) for the bands [b band, min(rows, (b + 1) band)) of rows [0, rows), on
// `threads` threads (0: one per core). make_body() is called once on each thread for the body it uses
// there, so a body may keep state between its bands (a cursor, a buffer). An exception thrown on any
// thread (std::bad_alloc) stops the bands not yet begun and is rethrown here once all threads are
// joined; a thread that cannot be started leaves its bands to the others.
template <class MakeBody>
void in_row_bands(int rows, int band, const MakeBody& make_body, int threads = 0) {
    const int bands = (rows + band - 1) / band;
    const int wanted = threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency());
    const int count = std::clamp(wanted, 1, std::max(1, bands));
    std::atomic<int> next{0};
    std::atomic<bool> failed{false};
    std::exception_ptr failure;
    std::mutex failure_mutex;
    const auto run = [&] {
        try {
            auto body = make_body();
            for (int b = next.fetch_add(1); b < bands && !failed.load(std::memory_order_relaxed); b = next.fetch_add(1)) {
                body(b * band, std::min(rows, (b + 1) * band));
            }
        } catch (...) {
            const std::lock_guard<std::mutex> lock(failure_mutex);
            if (!failure) failure = std::current_exception();
            failed = true;
        }
    };
    std::vector<std::thread> pool;
    try {
        pool.reserve(static_cast<std::size_t>(count - 1));
        for (int k = 1; k < count; ++k) pool.emplace_back(run);
    } catch (...) {  // no memory or no thread for more: the threads started and this one do every band
    }
    run();
    for (auto& thread : pool) thread.join();
    if (failure) std::rethrow_exception(failure);
}

}  // namespace perspective::internal
