// When to take the next probe: every interval, aligned to the wall clock (on the injected Clock),
// only while the sun is above a configured elevation. At night the next wake-up comes from the
// ephemeris (the next sunrise crossing), never from polling. Pure logic: no sleeping, no threads.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/ephemeris.hpp"

namespace skyprobe::daemon {

struct ScheduleOptions {
    Site site;
    Duration interval = std::chrono::seconds(60);
    double min_sun_elevation_deg = -6.0;
    // A wake-up that lands this far from the planned time (either way) counts as a clock jump.
    Duration clock_jump_tolerance = std::chrono::seconds(5);
};

struct Plan {
    enum class Kind {
        capture,  // take a probe at `at`
        recheck   // polar night (no sunrise within the ephemeris horizon): sleep until `at`, then plan again
    };
    Kind kind = Kind::capture;
    UtcTime at{};
    bool after_night = false;      // `at` is the first slot after the sun rises past the threshold
    std::uint64_t skipped_slots = 0;  // daylight slots missed because the previous probe overran
};

struct ClockJump {
    Duration amount{};  // actual - expected; positive: the clock jumped forward
    bool backwards() const { return amount < Duration::zero(); }
};

class Scheduler {
public:
    // Throws std::invalid_argument for a non-positive interval or an out-of-range elevation.
    explicit Scheduler(ScheduleOptions options);

    // The next action at or after `now`. Never returns a slot already handed out, so a probe that
    // overran its interval skips the missed slots instead of queueing them.
    Plan plan(UtcTime now);
    // Records that the slot `at` has been used (captured or failed).
    void mark_done(UtcTime slot);
    // After a sleep to `expected` returned at `now`: a jump beyond the tolerance, or empty. A
    // backwards jump forgets the last slot so the schedule re-aligns to the new time.
    std::optional<ClockJump> check_clock(UtcTime expected, UtcTime now);

    bool sun_up(UtcTime t) const;
    // The first interval-aligned instant at or after t.
    UtcTime align_up(UtcTime t) const;
    const ScheduleOptions& options() const { return options_; }
    std::optional<UtcTime> last_slot() const { return last_slot_; }

private:
    ScheduleOptions options_;
    std::optional<UtcTime> last_slot_;
};

}  // namespace skyprobe::daemon
