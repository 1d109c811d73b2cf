// Injectable time: the daemon, the cameras and the simulator never read the system clock directly,
// so a whole simulated day can run in seconds and tests are deterministic.
#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>

namespace skyprobe {

using Duration = std::chrono::nanoseconds;
using UtcTime = std::chrono::sys_time<Duration>;

inline Duration seconds_to_duration(double seconds) {
    return std::chrono::duration_cast<Duration>(std::chrono::duration<double>(seconds));
}
inline double duration_to_seconds(Duration d) { return std::chrono::duration<double>(d).count(); }

// ISO-8601 UTC with a 'Z' suffix and millisecond precision, e.g. 2026-12-13T10:15:00.000Z.
std::string format_iso8601_utc(UtcTime t);
// Compact form used in file names: 20261213T101500Z.
std::string format_compact_utc(UtcTime t);
// Parses ISO-8601 with an explicit zone (Z or ±HH:MM). A time without a zone is an error:
// throws std::invalid_argument naming the input.
UtcTime parse_iso8601(const std::string& text);

class Clock {
public:
    virtual ~Clock() = default;
    virtual UtcTime now() const = 0;
    // Blocks (or, for a manual clock, advances) until `now() >= t` or until interrupt() is called.
    // Returns false when interrupted.
    virtual bool sleep_until(UtcTime t) = 0;
    bool sleep_for(Duration d) { return sleep_until(now() + d); }
    // Wakes every sleeper; later sleeps return false at once until reset_interrupt().
    virtual void interrupt() = 0;
    virtual void reset_interrupt() = 0;
    // Real time per unit of clock time: 1 for the system clock, 1/speed for an accelerated clock,
    // 0 for a manual clock.
    virtual double real_seconds_per_clock_second() const = 0;
};

// The machine's real UTC clock.
std::unique_ptr<Clock> make_system_clock();
// Starts at `start` and runs `speed` times faster than real time (speed >= 1); used for demos
// and end-to-end tests of the daemon on the simulator.
std::unique_ptr<Clock> make_accelerated_clock(UtcTime start, double speed);

// A clock that only moves when slept on or advanced: sleeping is instantaneous. Used by the
// simulator-driven tests and benchmarks to run a day without waiting.
class ManualClock final : public Clock {
public:
    explicit ManualClock(UtcTime start) : now_(start) {}
    UtcTime now() const override;
    bool sleep_until(UtcTime t) override;
    void interrupt() override;
    void reset_interrupt() override;
    double real_seconds_per_clock_second() const override { return 0.0; }
    void advance(Duration d);

private:
    mutable std::mutex mutex_;
    UtcTime now_;
    bool interrupted_ = false;
};

}  // namespace skyprobe
