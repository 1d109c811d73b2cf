#include "skyprobe/daemon/scheduler.hpp"

#include <gtest/gtest.h>

namespace skyprobe::daemon {
namespace {

using namespace std::chrono_literals;

UtcTime utc(const std::string& iso) { return parse_iso8601(iso); }

ScheduleOptions zurich() {
    ScheduleOptions o;
    o.site = Site{47.3769, 8.5417, 408.0};
    return o;
}

TEST(Scheduler, SlotsAlignToTheWallClock) {
    Scheduler s(zurich());
    const Plan p = s.plan(utc("2026-06-21T10:00:17.250Z"));
    EXPECT_EQ(p.kind, Plan::Kind::capture);
    EXPECT_EQ(p.at, utc("2026-06-21T10:01:00Z"));
    EXPECT_FALSE(p.after_night);
    EXPECT_EQ(p.skipped_slots, 0u);
    // A time exactly on a slot is that slot.
    EXPECT_EQ(s.plan(utc("2026-06-21T10:05:00Z")).at, utc("2026-06-21T10:05:00Z"));
}

TEST(Scheduler, NeverHandsOutTheSameSlotTwice) {
    Scheduler s(zurich());
    s.mark_done(utc("2026-06-21T10:01:00Z"));
    // The probe finished quickly: the next slot follows.
    EXPECT_EQ(s.plan(utc("2026-06-21T10:01:00Z")).at, utc("2026-06-21T10:02:00Z"));
    EXPECT_EQ(s.plan(utc("2026-06-21T10:01:45Z")).at, utc("2026-06-21T10:02:00Z"));
}

TEST(Scheduler, OverrunningProbesSkipMissedSlots) {
    Scheduler s(zurich());
    s.mark_done(utc("2026-06-21T10:01:00Z"));
    const Plan p = s.plan(utc("2026-06-21T10:03:30Z"));
    EXPECT_EQ(p.at, utc("2026-06-21T10:04:00Z"));
    EXPECT_EQ(p.skipped_slots, 2u);  // 10:02 and 10:03 are not queued
}

TEST(Scheduler, OtherIntervals) {
    ScheduleOptions o = zurich();
    o.interval = 300s;
    Scheduler s(o);
    EXPECT_EQ(s.plan(utc("2026-06-21T10:00:01Z")).at, utc("2026-06-21T10:05:00Z"));
    o.interval = 0s;
    EXPECT_THROW(Scheduler{o}, std::invalid_argument);
    o.interval = 60s;
    o.min_sun_elevation_deg = 95;
    EXPECT_THROW(Scheduler{o}, std::invalid_argument);
}

TEST(Scheduler, NightWakesAtTheFirstSlotAfterSunrise) {
    Scheduler s(zurich());
    const Plan p = s.plan(utc("2026-12-13T20:00:00Z"));
    EXPECT_EQ(p.kind, Plan::Kind::capture);
    EXPECT_TRUE(p.after_night);
    EXPECT_TRUE(s.sun_up(p.at));
    EXPECT_FALSE(s.sun_up(p.at - 60s));
    // Civil dawn (-6°) in Zurich in mid December is around 06:35 UTC.
    EXPECT_GT(p.at, utc("2026-12-14T06:00:00Z"));
    EXPECT_LT(p.at, utc("2026-12-14T07:15:00Z"));
    EXPECT_EQ(p.at, s.align_up(p.at));
}

TEST(Scheduler, ThresholdIsConfigurable) {
    ScheduleOptions o = zurich();
    o.min_sun_elevation_deg = 10.0;
    Scheduler high(o);
    Scheduler civil(zurich());
    const UtcTime evening = utc("2026-12-13T15:30:00Z");  // sun below 10° but above -6° in Zurich
    EXPECT_TRUE(civil.sun_up(evening));
    EXPECT_FALSE(high.sun_up(evening));
    EXPECT_TRUE(high.plan(evening).after_night);
}

TEST(Scheduler, PolarNightRechecksWithoutPolling) {
    ScheduleOptions o;
    o.site = Site{78.22, 15.65, 10.0};  // Longyearbyen: no civil dawn in mid December
    Scheduler s(o);
    const UtcTime now = utc("2026-12-13T12:00:00Z");
    const Plan p = s.plan(now);
    EXPECT_EQ(p.kind, Plan::Kind::recheck);
    EXPECT_GE(p.at - now, std::chrono::hours(24));
}

TEST(Scheduler, PolarDayCapturesAroundTheClock) {
    ScheduleOptions o;
    o.site = Site{78.22, 15.65, 10.0};
    Scheduler s(o);
    const Plan midnight = s.plan(utc("2026-06-21T23:30:10Z"));
    EXPECT_EQ(midnight.kind, Plan::Kind::capture);
    EXPECT_FALSE(midnight.after_night);
    EXPECT_EQ(midnight.at, utc("2026-06-21T23:31:00Z"));
}

TEST(Scheduler, ClockJumps) {
    Scheduler s(zurich());
    s.mark_done(utc("2026-06-21T10:01:00Z"));
    EXPECT_FALSE(s.check_clock(utc("2026-06-21T10:02:00Z"), utc("2026-06-21T10:02:01Z")));
    const auto forward = s.check_clock(utc("2026-06-21T10:02:00Z"), utc("2026-06-21T11:02:00Z"));
    ASSERT_TRUE(forward);
    EXPECT_FALSE(forward->backwards());
    EXPECT_TRUE(s.last_slot());  // forward: keep going from the new time
    const auto backward = s.check_clock(utc("2026-06-21T10:02:00Z"), utc("2026-06-21T09:02:00Z"));
    ASSERT_TRUE(backward);
    EXPECT_TRUE(backward->backwards());
    // Kept: the next slot is the first after the last one used, never one an hour back that the
    // archive already holds a probe for.
    EXPECT_EQ(s.last_slot(), utc("2026-06-21T10:01:00Z"));
    EXPECT_EQ(s.plan(utc("2026-06-21T09:02:00Z")).at, utc("2026-06-21T10:02:00Z"));
}

// A whole day on a ManualClock, driven like the service drives it: every daylight minute gets
// exactly one probe, none at night, and the night costs one plan, not hundreds of polls.
TEST(Scheduler, ADayOnAManualClock) {
    ManualClock clock(utc("2026-12-13T00:00:00Z"));
    Scheduler s(zurich());
    int captures = 0;
    int night_plans = 0;
    int daylight_captures_checked = 0;
    UtcTime previous{};
    const UtcTime end = utc("2026-12-14T00:00:00Z");
    while (clock.now() < end) {
        const Plan p = s.plan(clock.now());
        if (p.at >= end) break;
        if (p.after_night || p.kind == Plan::Kind::recheck) ++night_plans;
        ASSERT_TRUE(clock.sleep_until(p.at));
        if (p.kind != Plan::Kind::capture) continue;
        ASSERT_TRUE(s.sun_up(clock.now()));
        if (captures > 0 && !p.after_night) {
            EXPECT_EQ(p.at - previous, std::chrono::seconds(60));
            ++daylight_captures_checked;
        }
        previous = p.at;
        s.mark_done(p.at);
        ++captures;
        clock.advance(std::chrono::seconds(20));  // the probe
    }
    // Zurich, 13 Dec: civil dawn ~06:35 UTC, civil dusk ~16:20 UTC: about 585 one-minute slots.
    EXPECT_GT(captures, 550);
    EXPECT_LT(captures, 620);
    EXPECT_EQ(night_plans, 1);  // the pre-dawn wake-up; the evening ends the loop at `end`
    EXPECT_EQ(daylight_captures_checked, captures - 1);
}

}  // namespace
}  // namespace skyprobe::daemon
