// The row-parallel helper covers every row exactly once, in either split, and a worker's exception
// reaches the caller instead of ending the process.
#include <atomic>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "skyprobe/base/parallel_rows.hpp"

namespace skyprobe {
namespace {

TEST(ParallelRows, BandsCoverEveryRowOnceInOrder) {
    for (const int rows : {0, 1, 7, 100, 1001}) {
        for (const int bands : {1, 2, 3, 8}) {
            std::vector<std::atomic<int>> seen(static_cast<std::size_t>(rows));
            std::vector<int> begins(static_cast<std::size_t>(bands), -1);
            std::vector<int> ends(static_cast<std::size_t>(bands), -1);
            parallel_row_bands(rows, bands, [&](int begin, int end, int band) {
                begins[static_cast<std::size_t>(band)] = begin;
                ends[static_cast<std::size_t>(band)] = end;
                for (int y = begin; y < end; ++y) ++seen[static_cast<std::size_t>(y)];
            });
            for (int y = 0; y < rows; ++y) EXPECT_EQ(seen[static_cast<std::size_t>(y)], 1) << rows << " " << bands;
            EXPECT_EQ(begins.front(), 0);
            EXPECT_EQ(ends.back(), rows);
            for (int b = 1; b < bands; ++b) EXPECT_EQ(begins[static_cast<std::size_t>(b)], ends[static_cast<std::size_t>(b - 1)]);
        }
    }
}

TEST(ParallelRows, InterleavedBlocksCoverEveryRowOnce) {
    for (const int rows : {0, 5, 16, 17, 333}) {
        for (const int threads : {0, 1, 2, 5, 200}) {
            std::vector<std::atomic<int>> seen(static_cast<std::size_t>(rows));
            parallel_rows(rows, threads, [&](int y) { ++seen[static_cast<std::size_t>(y)]; });
            for (int y = 0; y < rows; ++y) EXPECT_EQ(seen[static_cast<std::size_t>(y)], 1) << rows << " " << threads;
        }
    }
}

TEST(ParallelRows, AWorkersExceptionReachesTheCallerAfterEveryBandFinished) {
    for (const int thrower : {0, 1, 3}) {
        std::atomic<int> finished{0};
        try {
            run_in_bands(4, [&](int band) {
                if (band == thrower) throw std::runtime_error("band " + std::to_string(band));
                ++finished;
            });
            FAIL() << "no exception";
        } catch (const std::runtime_error& e) {
            EXPECT_EQ(std::string(e.what()), "band " + std::to_string(thrower));
        }
        EXPECT_EQ(finished.load(), 3);
    }
    EXPECT_THROW(parallel_rows(100, 2, [](int y) {
                     if (y == 70) throw std::invalid_argument("row 70");
                 }),
                 std::invalid_argument);
}

}  // namespace
}  // namespace skyprobe
