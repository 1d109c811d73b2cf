// The daemon in-process on the simulator through a clock-sped dusk at ISO 100 and 2 s frames: the
// probes it takes with the sun below the horizon measure almost none of the sky, and none of them
// is archived.
// Each attempt is in the catalog's failures table and in /metrics, and the status says why.
#include <httplib.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "daemon/started_service.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/hdr/sky_measure.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;

// The evening crossing of `elevation_deg` on 2026-06-21 at the test site.
UtcTime test_dusk(double elevation_deg) {
    const auto t = next_sun_crossing(test_site(), parse_iso8601("2026-06-21T12:00:00Z"), elevation_deg, false);
    if (!t) throw std::runtime_error("no dusk at the test site");
    return *t;
}

std::vector<FailureRow> unmeasurable_attempts(Catalog& catalog) {
    std::vector<FailureRow> rows;
    for (auto& f : catalog.failures(std::nullopt, std::nullopt, 1000)) {
        if (f.reason.rfind("sky_unmeasurable:", 0) == 0) rows.push_back(std::move(f));
    }
    return rows;
}

// A clear evening from the sun at `start_elevation_deg`, on frames that cannot gain: ISO 100 and
// 2 s at f/4 are all there is.
DaemonConfig dusk_config(const fs::path& data_dir, double start_elevation_deg) {
    DaemonConfig config = simulator_config(data_dir);
    config.camera.simulator.scene = "clear";
    config.camera.iso = 100;
    config.camera.max_iso = 100;
    config.camera.max_exposure_s = 2.0;
    config.camera.long_exposure_cap_s = 2.0;
    config.clock.start = test_dusk(start_elevation_deg);
    return config;
}

TEST(SkyUnmeasurable, ADuskTooDarkForTheFramesIsRecordedAndNeverArchived) {
    TempDir dir("dusk");
    const DaemonConfig config = dusk_config(dir.path / "data", -4.5);
    const auto running = started_service(config);
    Service& service = *running;
    // Two attempts at least: the evening's prediction may end the day right after them.
    ASSERT_TRUE(wait_for([&] { return unmeasurable_attempts(service.catalog()).size() >= 2; }, 60s))
        << "fewer than 2 sky_unmeasurable attempts within 60 s";

    EXPECT_EQ(service.catalog().totals().probes, 0);
    EXPECT_FALSE(fs::exists(dir.path / "data" / "probes") &&
                 std::any_of(fs::recursive_directory_iterator(dir.path / "data" / "probes"),
                             fs::recursive_directory_iterator(),
                             [](const fs::directory_entry& e) { return e.path().extension() == ".exr"; }))
        << "an EXR was written for a probe that measured nothing";
    for (const auto& f : unmeasurable_attempts(service.catalog())) {
        EXPECT_GE(f.time, test_dusk(-4.5));
        EXPECT_NE(f.reason.find("frames="), std::string::npos) << f.reason;
        EXPECT_NE(f.reason.find("sun_elevation_deg=-"), std::string::npos) << f.reason;
        EXPECT_NE(f.reason.find("valid_sky_fraction=0."), std::string::npos) << f.reason;
    }

    const ServiceStatus status = service.status();
    EXPECT_EQ(status.probes_today, 0);
    EXPECT_FALSE(status.last_probe.has_value());
    EXPECT_EQ(status.consecutive_failures, 0u) << "a dark sky is no failure of the rig";
    ASSERT_TRUE(status.sky_unmeasurable.has_value());
    EXPECT_LT(status.sky_unmeasurable->valid_sky_fraction, config.schedule.min_valid_sky_fraction);
    EXPECT_LT(status.sky_unmeasurable->sun_elevation_deg, -4.4);
    EXPECT_GE(status.sky_unmeasurable->frames, 1);
    EXPECT_EQ(status.sky_unmeasurable->message.rfind("too dark to measure (sun \u2212", 0), 0u)
        << status.sky_unmeasurable->message;
    EXPECT_NE(status.sky_unmeasurable->message.find(" cd/m\u00b2 at the zenith)"), std::string::npos);
    EXPECT_NE(status.summary().find("too dark to measure"), std::string::npos) << status.summary();

    httplib::Client c("127.0.0.1", service.http_port());
    const auto s = c.Get("/api/v1/status");
    ASSERT_TRUE(s);
    const auto j = nlohmann::json::parse(s->body);
    EXPECT_EQ(j["sky_unmeasurable"]["message"], status.sky_unmeasurable->message) << j.dump();
    EXPECT_EQ(j["probes_today"], 0);
    const auto m = c.Get("/metrics");
    ASSERT_TRUE(m);
    EXPECT_NE(m->body.find("skyprobe_probes_total 0\n"), std::string::npos);
    EXPECT_GE(service.metrics().unmeasurable_probes(), 2u);
    EXPECT_NE(m->body.find("skyprobe_probes_skipped_total{reason=\"sky_unmeasurable\"} "), std::string::npos);
    EXPECT_EQ(m->body.find("skyprobe_probes_skipped_total{reason=\"sky_unmeasurable\"} 0\n"), std::string::npos);
    service.stop();
}

TEST(SkyUnmeasurable, AShareOfZeroArchivesEveryProbe) {
    TempDir dir("dusk-zero");
    DaemonConfig config = dusk_config(dir.path / "data", -4.5);
    config.schedule.min_valid_sky_fraction = 0.0;
    const auto running = started_service(config);
    Service& service = *running;
    ASSERT_TRUE(wait_for([&] { return service.catalog().totals().probes >= 2; }, 60s));
    EXPECT_TRUE(unmeasurable_attempts(service.catalog()).empty());
    EXPECT_FALSE(service.status().sky_unmeasurable.has_value());
    service.stop();
}

// Through a clock-sped evening at ISO 100 and 2 s (the clear sky becomes unmeasurable a degree or
// two above the horizon, far above the −6° gate): the daemon predicts from its probes where the sky
// will be too dark, stops there with few skipped attempts, says so, and wakes at the matching dawn
// elevation, the lowest at which it archived a probe.
TEST(SkyUnmeasurable, TheEveningEndsWhereTheSkyStopsBeingMeasurableAndDawnStartsThere) {
    TempDir dir("evening");
    const DaemonConfig config = dusk_config(dir.path / "data", 6.0);
    const auto running = started_service(config);
    Service& service = *running;
    const bool slept = wait_for(
        [&] {
            const auto s = service.status();
            return s.state == ServiceState::sleeping && s.night_rule.has_value();
        },
        90s);
    ASSERT_TRUE(slept) << service.status().summary();
    const ServiceStatus night = service.status();
    EXPECT_EQ(*night.night_rule, StopRule::sky_measurability) << night.summary();
    ASSERT_TRUE(night.dusk_floor_deg.has_value());
    EXPECT_GT(*night.dusk_floor_deg, config.schedule.min_sun_elevation_deg);
    EXPECT_NE(night.summary().find("day ended by sky_measurability"), std::string::npos) << night.summary();

    const auto archived = service.catalog().all_probes();
    ASSERT_GE(archived.size(), 3u);
    double lowest_deg = 90.0;
    for (const auto& p : archived) {
        lowest_deg = std::min(lowest_deg, p.sun_elevation_deg);
        const Probe probe = read_probe_exr(dir.path / "data" / p.exr_path);
        EXPECT_GE(measure_sky(probe).valid_sky_fraction, config.schedule.min_valid_sky_fraction) << p.exr_path;
    }
    // The prediction stops the evening within a few slots of the first unmeasurable probe.
    EXPECT_LE(unmeasurable_attempts(service.catalog()).size(), 3u);
    EXPECT_NEAR(night.wake_elevation_deg, lowest_deg, 1e-9);
    ASSERT_TRUE(night.sleeping_until.has_value());
    // The wake-up is the first minute at or after the sun's dawn crossing of that elevation.
    const double wake_sun_deg = sun_position(test_site(), *night.sleeping_until).elevation_deg;
    EXPECT_GE(wake_sun_deg, lowest_deg - 1e-6);
    EXPECT_LT(wake_sun_deg, lowest_deg + 0.5);
    EXPECT_GT(*night.sleeping_until, test_dusk(-6.0));

    // At dawn the first attempt is at that elevation, not at −6°.
    const UtcTime wake = *night.sleeping_until;
    const bool woke = wait_for(
        [&] {
            const auto all = service.catalog().all_probes();
            return !all.empty() && all.back().capture_start >= wake;
        },
        120s, 100ms);
    ASSERT_TRUE(woke) << service.status().summary();
    const auto morning = service.catalog().all_probes().back();
    EXPECT_GE(morning.sun_elevation_deg, lowest_deg - 0.05);
    service.stop();
}

}  // namespace
}  // namespace skyprobe::daemon
