// The one way work is split over threads: bands of rows, each on its own thread (the first on the
// caller's). Every worker's exception is caught and the first one rethrown in the caller once all
// have finished, because an exception escaping a std::thread ends the process.
#pragma once

#include <algorithm>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace skyprobe {

// Runs task(band) for every band in [0, bands): band 0 on the calling thread, the others on
// threads of their own. Rethrows the lowest band's exception after every band has finished.
template <class Task>
void run_in_bands(int bands, Task&& task) {
    const int n = std::max(1, bands);
    std::vector<std::exception_ptr> errors(static_cast<std::size_t>(n));
    auto guarded = [&](int band) {
        try {
            task(band);
        } catch (...) {
            errors[static_cast<std::size_t>(band)] = std::current_exception();
        }
    };
    std::vector<std::thread> workers;
    workers.reserve(static_cast<std::size_t>(n - 1));
    for (int band = 1; band < n; ++band) workers.emplace_back(guarded, band);
    guarded(0);
    for (auto& w : workers) w.join();
    for (auto& e : errors)
        if (e) std::rethrow_exception(e);
}

// Rows [0, rows) in `bands` contiguous bands of near-equal height: fn(row_begin, row_end, band).
template <class Fn>
void parallel_row_bands(int rows, int bands, Fn&& fn) {
    const int n = std::max(1, bands);
    run_in_bands(n, [&](int band) {
        const int begin = static_cast<int>(static_cast<long long>(rows) * band / n);
        const int end = static_cast<int>(static_cast<long long>(rows) * (band + 1) / n);
        fn(begin, end, band);
    });
}

// Rows in interleaved blocks of 16 over `threads` threads (at most 64), so that rows of uneven cost
// (those crossing a fisheye's image circle) are shared evenly: fn(y) for every row.
template <class Fn>
void parallel_rows(int rows, int threads, Fn&& fn) {
    constexpr int kBlock = 16;
    const int n = std::max(1, std::min(threads, 64));
    run_in_bands(n, [&](int band) {
        for (int y0 = band * kBlock; y0 < rows; y0 += n * kBlock) {
            const int y1 = std::min(rows, y0 + kBlock);
            for (int y = y0; y < y1; ++y) fn(y);
        }
    });
}

}  // namespace skyprobe
