// Internal: the simulator's guard against non-finite pixels.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

namespace skyprobe::sim {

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
