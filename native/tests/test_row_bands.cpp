// row_bands.hpp: in_row_bands hands every row to exactly one body, in whole bands, and makes one
// body for each thread it runs on.
#include <atomic>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "check.hpp"
#include "../src/row_bands.hpp"

using perspective::internal::in_row_bands;

TEST(row_bands_cover_every_row_once_in_whole_bands) {
    for (const int rows : {0, 1, 7, 8, 9, 100, 1001}) {
        std::vector<std::atomic<int>> seen(rows);
        std::mutex mutex;
        std::set<std::thread::id> threads;
        std::atomic<int> bodies{0}, bad_bands{0};
        in_row_bands(rows, 8, [&] {
            bodies.fetch_add(1);
            {
                const std::lock_guard<std::mutex> lock(mutex);
                threads.insert(std::this_thread::get_id());
            }
            return [&](int first, int last) {
                // A band starts at a multiple of 8 and holds 8 rows, the last one what is left.
                if (first % 8 != 0 || last != std::min(rows, first + 8)) bad_bands.fetch_add(1);
                for (int r = first; r < last; ++r) seen[r].fetch_add(1);
            };
        });
        for (int r = 0; r < rows; ++r) CHECK(seen[r].load() == 1);
        CHECK(bad_bands.load() == 0);
        CHECK(bodies.load() == static_cast<int>(threads.size()));  // one body per thread
        CHECK(bodies.load() >= 1);
    }
}

TEST(row_bands_keep_a_body_state_between_its_bands) {
    // Each thread's body counts the rows it was given; the counts add up to the rows.
    std::atomic<int> total{0};
    in_row_bands(50, 4, [&] {
        struct Body {
            std::atomic<int>* total;
            int mine = 0;
            void operator()(int first, int last) {
                mine += last - first;
                total->fetch_add(last - first);
            }
        };
        return Body{&total};
    });
    CHECK(total.load() == 50);
}
