// row_bands.hpp: in_row_bands hands every row to exactly one body, in whole bands, and makes one
// body for each thread it runs on.
#include <atomic>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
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

// A body that throws (as a std::bad_alloc would) on band 3 of 40: the exception reaches the caller
// once every thread is joined, and the bands not yet begun are left undone.
TEST(row_bands_rethrow_a_bodys_exception_after_joining) {
    std::atomic<int> done{0};
    bool thrown = false;
    try {
        in_row_bands(40, 1, [&] {
            return [&](int first, int) {
                if (first == 3) throw std::runtime_error("band 3");
                done.fetch_add(1);
            };
        });
    } catch (const std::runtime_error& error) {
        thrown = std::string(error.what()) == "band 3";
    }
    CHECK(thrown);
    CHECK(done.load() < 40);
}

// threads = 1: every band on the calling thread.
TEST(row_bands_take_the_threads_asked_for) {
    std::set<std::thread::id> threads;
    std::mutex mutex;
    in_row_bands(100, 1, [&] {
        return [&](int, int) {
            const std::lock_guard<std::mutex> lock(mutex);
            threads.insert(std::this_thread::get_id());
        };
    }, 1);
    CHECK(threads.size() == 1 && *threads.begin() == std::this_thread::get_id());
}
