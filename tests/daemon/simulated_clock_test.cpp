// The first run's clock: the simulator without a clock.start runs from the site's next daylight
// (in real time), says so in its status, and a real camera always runs on the real clock.
#include <gtest/gtest.h>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;

DaemonConfig sim_without_clock() {
    DaemonConfig c;
    c.site.site = test_site();
    c.camera.backend = "sim";
    return c;
}

TEST(SimulatedClock, AtNightStartsAtTheNextDaylight) {
    const UtcTime midnight = parse_iso8601("2026-06-21T00:00:00+02:00");
    const UtcTime start = next_simulated_daylight(sim_without_clock(), midnight);
    EXPECT_GT(start, midnight);
    EXPECT_LT(start - midnight, 12h);  // the same morning, not a day later
    EXPECT_NEAR(sun_position(test_site(), start).elevation_deg, kSimulatedDaylightElevation_deg, 0.05);
    EXPECT_LT(sun_position(test_site(), start - 10min).elevation_deg, kSimulatedDaylightElevation_deg);
}

TEST(SimulatedClock, InDaylightStartsNow) {
    const UtcTime noon = parse_iso8601("2026-06-21T12:00:00+02:00");
    EXPECT_EQ(next_simulated_daylight(sim_without_clock(), noon), noon);
}

TEST(SimulatedClock, NeverBeforeTheSchedulesThreshold) {
    DaemonConfig c = sim_without_clock();
    c.schedule.min_sun_elevation_deg = 30.0;
    const UtcTime start = next_simulated_daylight(c, parse_iso8601("2026-06-21T00:00:00+02:00"));
    EXPECT_NEAR(sun_position(test_site(), start).elevation_deg, 30.0, 0.05);
}

TEST(SimulatedClock, PolarNightFallsBackToTheRealTime) {
    DaemonConfig c = sim_without_clock();
    c.site.site = Site{78.2, 15.6, 0.0};  // Svalbard in December: the sun never rises
    const UtcTime now = parse_iso8601("2026-12-21T12:00:00Z");
    EXPECT_EQ(next_simulated_daylight(c, now), now);
}

TEST(SimulatedClock, ConfiguredClockRunsInRealTimeFromDaylight) {
    const auto clock = make_configured_clock(sim_without_clock());
    EXPECT_EQ(clock->real_seconds_per_clock_second(), 1.0);
    EXPECT_GE(sun_position(test_site(), clock->now()).elevation_deg, kSimulatedDaylightElevation_deg - 0.05);
}

TEST(SimulatedClock, AGivenStartIsKept) {
    DaemonConfig c = sim_without_clock();
    c.clock.start = parse_iso8601("2026-06-21T01:00:00Z");  // night at the site: kept as given
    const auto clock = make_configured_clock(c);
    EXPECT_LT(std::chrono::abs(clock->now() - *c.clock.start), 5s);
}

TEST(SimulatedClock, ARealCameraAlwaysRunsOnTheRealClock) {
    DaemonConfig c = sim_without_clock();
    c.camera.backend = "gphoto2";
    c.calibration_file = "/nonexistent/calibration.json";
    const auto clock = make_configured_clock(c);
    EXPECT_EQ(clock->real_seconds_per_clock_second(), 1.0);
    EXPECT_LT(std::chrono::abs(clock->now() - std::chrono::time_point_cast<Duration>(std::chrono::system_clock::now())),
              2s);
}

TEST(SimulatedClock, TheStatusSaysSimulatedClockPlainly) {
    TempDir dir("simclock");
    DaemonConfig c = simulator_config(dir.path / "data");  // clock.start before a June dawn, 600x
    ServiceOptions options;
    options.config = c;
    options.serve_http = false;
    Service service(std::move(options));
    service.start();
    const ServiceStatus s = service.status();
    service.stop();
    EXPECT_TRUE(s.clock_simulated);
    EXPECT_LT(s.clock_offset_s, -3600.0);  // June 2026, before today
}

}  // namespace
}  // namespace skyprobe::daemon
