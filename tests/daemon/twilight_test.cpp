// The twilight prediction and the scheduler's measurability floor, as pure logic.
#include <gtest/gtest.h>

#include <cmath>

#include "skyprobe/daemon/scheduler.hpp"
#include "skyprobe/daemon/twilight.hpp"

namespace skyprobe::daemon {
namespace {

TEST(TwilightPredictor, ALineThroughTheEveningsMarginsPredictsWhereItReachesZero) {
    TwilightPredictor p;
    EXPECT_FALSE(p.dusk_floor_deg().has_value());
    // 2 stops per degree, zero at −3.5°.
    for (double e : {1.0, 0.6, 0.2, -0.2}) p.add(e, 2.0 * (e + 3.5), true, true);
    ASSERT_TRUE(p.dusk_floor_deg().has_value());
    EXPECT_NEAR(*p.dusk_floor_deg(), -3.5, 1e-9);
    // Only the last kMaxSamples count; a morning probe starts afresh.
    for (int k = 0; k < 10; ++k) p.add(-0.4 - 0.1 * k, 1.0 * (-0.4 - 0.1 * k + 4.0), true, true);
    EXPECT_EQ(p.samples(), TwilightPredictor::kMaxSamples);
    EXPECT_NEAR(*p.dusk_floor_deg(), -4.0, 1e-9);
    p.add(-3.0, 2.0, false, true);
    EXPECT_EQ(p.samples(), 0u);
    EXPECT_FALSE(p.dusk_floor_deg().has_value());
}

TEST(TwilightPredictor, FlatNarrowOrHighSamplesPredictNothingAndSteepOnesAreBounded) {
    TwilightPredictor flat;
    for (double e : {2.0, 1.0, 0.0}) flat.add(e, 5.0, true, true);
    EXPECT_FALSE(flat.dusk_floor_deg().has_value());
    TwilightPredictor narrow;
    narrow.add(1.0, 4.0, true, true);
    narrow.add(0.9, 3.8, true, true);
    EXPECT_FALSE(narrow.dusk_floor_deg().has_value());
    TwilightPredictor high;
    for (double e : {30.0, 20.0, 10.0}) high.add(e, e, true, true);
    EXPECT_EQ(high.samples(), 0u);
    // A cloud: 10 stops lost over half a degree. Taken at 4 stops per degree from the last sample.
    TwilightPredictor steep;
    steep.add(3.0, 12.0, true, true);
    steep.add(2.5, 2.0, true, true);
    ASSERT_TRUE(steep.dusk_floor_deg().has_value());
    EXPECT_NEAR(*steep.dusk_floor_deg(), 2.5 - 2.0 / TwilightPredictor::kMaxSlopeStopsPerDeg, 1e-9);
}

TEST(TwilightPredictor, TwoUnmeasuredProbesInARowEndTheEveningWhereTheLastWas) {
    TwilightPredictor p;
    for (double e : {3.0, 2.8}) p.add(e, 6.0 + e, true, true);  // too narrow a span for a line
    p.add(2.6, std::nullopt, true, false);
    EXPECT_FALSE(p.dusk_floor_deg().has_value() && *p.dusk_floor_deg() > 2.0) << "one may be a cloud";
    p.add(2.4, std::nullopt, true, true);  // measured again: the count starts over
    p.add(2.2, std::nullopt, true, false);
    p.add(2.0, std::nullopt, true, false);
    ASSERT_TRUE(p.dusk_floor_deg().has_value());
    EXPECT_DOUBLE_EQ(*p.dusk_floor_deg(), 2.0);
    p.add(-4.0, std::nullopt, false, false);  // dawn
    EXPECT_FALSE(p.dusk_floor_deg().has_value());
}

TEST(TwilightMargin, TheLongestAllowedFrameSetsTheMargin) {
    CameraCapabilities caps;
    caps.shutter_speeds_s = standard_shutter_speeds_s(1.0 / 8000, 30.0);
    caps.f_numbers = standard_f_numbers(4.0, 22.0);
    caps.isos = {100, 200, 400, 800, 1600, 3200};
    SkyRadianceSummary summary;
    summary.low_dn_per_exposure = 400.0;
    summary.high_dn_per_exposure = 1600.0;  // median 800 DN per unit factor
    StrategyLimits limits;                  // f/4 2 s ISO 100: factor 0.125 → 100 DN, 500 needed
    EXPECT_NEAR(*measurability_margin_stops(summary, caps, limits), std::log2(100.0 / 500.0), 1e-9);
    limits.max_iso = 1600;
    limits.long_exposure_cap_s = 8.0;  // 4 more stops of ISO and 2 of time
    EXPECT_NEAR(*measurability_margin_stops(summary, caps, limits), std::log2(100.0 * 16 * 4 / 500.0), 1e-9);
    EXPECT_FALSE(measurability_margin_stops(SkyRadianceSummary{}, caps, limits).has_value());
}

TEST(SchedulerFloor, TheDuskFloorEndsTheDayAndTheDawnFloorSetsTheWakeUp) {
    ScheduleOptions o;
    o.site = Site{47.3769, 8.5417, 408.0};
    Scheduler s(o);
    const UtcTime dusk_minus_3 = *next_sun_crossing(o.site, parse_iso8601("2026-06-21T12:00:00Z"), -3.0, false);
    const UtcTime dusk_minus_5 = *next_sun_crossing(o.site, parse_iso8601("2026-06-21T12:00:00Z"), -5.0, false);
    // Fixed rule: −3° is still day.
    EXPECT_EQ(s.plan(dusk_minus_3 + std::chrono::minutes(2)).kind, Plan::Kind::capture);
    EXPECT_FALSE(s.plan(dusk_minus_3 + std::chrono::minutes(2)).after_night);
    s.set_measurability_floor({-2.5, -4.0});
    const Plan night = s.plan(dusk_minus_3 + std::chrono::minutes(2));
    EXPECT_TRUE(night.after_night);
    EXPECT_EQ(night.rule, StopRule::sky_measurability);
    EXPECT_DOUBLE_EQ(night.wake_elevation_deg, -4.0);
    const double wake_deg = sun_position(o.site, night.at).elevation_deg;
    EXPECT_GE(wake_deg, -4.0);
    EXPECT_LT(wake_deg, -3.7);
    EXPECT_TRUE(sun_position(o.site, night.at + std::chrono::minutes(10)).elevation_deg > wake_deg);
    // Floors below min_sun_elevation_deg change nothing.
    s.set_measurability_floor({-9.0, -9.0});
    const Plan fixed = s.plan(dusk_minus_5 + std::chrono::hours(1));
    EXPECT_EQ(fixed.rule, StopRule::min_sun_elevation);
    EXPECT_DOUBLE_EQ(fixed.wake_elevation_deg, -6.0);
    EXPECT_STREQ(to_string(StopRule::sky_measurability), "sky_measurability");
}

}  // namespace
}  // namespace skyprobe::daemon
