#include "skyprobe/daemon/clock_steps.hpp"

namespace skyprobe::daemon {

std::optional<Duration> ClockStepWatch::observe(UtcTime clock_now, std::chrono::steady_clock::time_point steady_now,
                                                double real_per_clock) {
    std::optional<Duration> step;
    if (last_clock_ && real_per_clock > 0.0) {
        const double steady_s = std::chrono::duration<double>(steady_now - last_steady_).count();
        const Duration expected = seconds_to_duration(steady_s / real_per_clock);
        const Duration amount = (clock_now - *last_clock_) - expected;
        if (amount > tolerance_ || -amount > tolerance_) step = amount;
    }
    last_clock_ = clock_now;
    last_steady_ = steady_now;
    return step;
}

void ClockStepWatch::record(Duration amount, UtcTime seen_at, std::optional<UtcTime> captures_resume_at) {
    ++steps_.count;
    steps_.last_seen_at = seen_at;
    steps_.last_amount_s = duration_to_seconds(amount);
    steps_.captures_resume_at = amount < Duration::zero() ? captures_resume_at : std::nullopt;
}

}  // namespace skyprobe::daemon
