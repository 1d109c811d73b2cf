// Internal: row-block parallelism for the simulator's per-pixel loops.
#pragma once

#include <algorithm>
#include <cstdint>
#include <exception>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <spdlog/spdlog.h>

#include "sky_model.hpp"

namespace skyprobe::sim {

template <class RowFn>
void parallel_rows(int height, int threads, RowFn row_fn) {
    constexpr int kBlock = 16;  // interleaved blocks balance the circle's uneven rows
    const int n = std::max(1, std::min(threads, 64));
    auto worker = [&](int index, std::exception_ptr& error) {
        try {
            for (int y0 = index * kBlock; y0 < height; y0 += n * kBlock) {
                const int y1 = std::min(height, y0 + kBlock);
                for (int y = y0; y < y1; ++y) row_fn(y);
            }
        } catch (...) {
            error = std::current_exception();
        }
    };
    std::vector<std::exception_ptr> errors(static_cast<std::size_t>(n));
    std::vector<std::thread> pool;
    for (int i = 1; i < n; ++i) pool.emplace_back(worker, i, std::ref(errors[static_cast<std::size_t>(i)]));
    worker(0, errors[0]);
    for (auto& t : pool) t.join();
    for (auto& e : errors)
        if (e) std::rethrow_exception(e);
}

// A parallel_rows loop counts each row's non-finite values in that row's own slot (no shared
// counter between threads). A simulator that produced any is broken, so the total is logged as
// `event` and thrown rather than handed on as a silently wrong image.
inline void throw_if_nonfinite(const std::vector<std::uint64_t>& nonfinite_per_row, const char* event,
                               const char* values) {
    std::uint64_t bad = 0;
    for (auto b : nonfinite_per_row) bad += b;
    if (bad == 0) return;
    spdlog::error("event={} pixels={}", event, bad);
    throw std::runtime_error("simulator produced " + std::to_string(bad) + " non-finite " + values + " values");
}

}  // namespace skyprobe::sim
