// skyprobed, the real binary, on the gphoto2 backend: the PTP/IP emulator in this process serves
// the simulator's sky through real libgphoto2 in the daemon, and the HTTP API on 127.0.0.1 shows
// the probes as taken by a (non-simulated) gphoto2 camera.
//
// A real camera runs in real time (the daemon refuses clock.speed with gphoto2), so the "morning"
// is real: the site's longitude is chosen from the current UTC time so that it is about 09:00
// local solar time there, and daemon and emulator both see the sun where it really is now. Small
// frames, a 2 s interval and a short exposure cap keep the run to a few probes in ~15 s.
#include <httplib.h>

#include <cmath>
#include <memory>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon_on_emulator.hpp"

namespace skyprobe::test {
namespace {

using namespace skyprobe::daemon::testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

std::optional<json> get_json(httplib::Client& client, const std::string& path) {
    auto r = client.Get(path);
    if (!r || r->status != 200) return std::nullopt;
    return json::parse(r->body, nullptr, false);
}

TEST(DaemonOnGphoto2, AMorningOfProbesThroughLibgphoto2ShowsInTheApi) {
    TempDir dir("gphoto2-e2e");
    auto clock = make_system_clock();
    const EmulatedSky sky = emulated_sky(dir.path, *clock, 9.0, 240, 160);

    // Real time for the shutter too: a 0.25 s exposure keeps the emulator busy for 0.25 s.
    emulator::EmulatorOptions emu_options = fast_emulator_options();
    emu_options.real_seconds_per_exposure_second = 1.0;
    emulator::PtpIpEmulator emu(emu_options, emulator::simulator_source(*sky.simulator, *clock));
    emu.start();
    const fs::path config = write_gphoto2_daemon_config(dir.path, sky, emu.gphoto2_port());

    temporary_home();  // libgphoto2 in the daemon keeps its settings under $HOME: it inherits the test's
    Daemon d({"--config", config.string()}, dir.path / "skyprobed.log");

    ASSERT_TRUE(wait_for([&] { return d.port().has_value(); }, 10s)) << d.log();
    httplib::Client client("127.0.0.1", *d.port());
    const auto stored = [&] {
        const auto page = get_json(client, "/api/v1/probes");
        return page && !page->is_discarded() ? (*page)["count"].get<int>() : 0;
    };
    ASSERT_TRUE(wait_for([&] { return stored() >= 2; }, 20s, 100ms)) << d.log();
    // A camera fault in the middle of the morning: the connection drops mid-transfer once. The
    // ladder mends it and the probes go on; the daemon never goes down.
    emu.inject(emulator::Fault::drop_mid_transfer, 1);
    const int stored_before_fault = stored();
    ASSERT_TRUE(wait_for([&] { return emu.stats().connections >= 2 && stored() >= stored_before_fault + 1; }, 15s,
                         100ms))
        << d.log();
    const std::string log = d.log();
    EXPECT_NE(log.find("event=camera_opened backend=gphoto2"), std::string::npos) << log;
    EXPECT_TRUE(log.find("event=camera_recovery step=retry_frame") != std::string::npos ||
                log.find("event=camera_recovery step=reopen") != std::string::npos)
        << log;

    const auto status = get_json(client, "/api/v1/status");
    ASSERT_TRUE(status && !status->is_discarded());
    EXPECT_EQ((*status)["camera"]["backend"], "gphoto2") << status->dump(2);
    EXPECT_EQ((*status)["camera"]["simulated"], false);
    EXPECT_EQ((*status)["camera"]["connected"], true);
    EXPECT_EQ((*status)["clock"]["speed"], 1.0);
    // The recovery ladder behind the camera, and the fault it mended, in status and /metrics.
    const json& recovery = (*status)["camera"]["recovery"];
    EXPECT_EQ(recovery["ladder"], true) << recovery.dump(2);
    EXPECT_EQ(recovery["available"], true);
    EXPECT_EQ(recovery["port"], emu.gphoto2_port());
    EXPECT_GE(recovery["recoveries"].get<int>(), 1) << recovery.dump(2);
    EXPECT_GE(recovery["steps"]["retry_frame"].get<int>() + recovery["steps"]["reopen"].get<int>(), 1);
    const auto metrics = client.Get("/metrics");
    ASSERT_TRUE(metrics);
    EXPECT_NE(metrics->body.find("skyprobe_camera_available 1"), std::string::npos) << metrics->body;
    EXPECT_NE(metrics->body.find("skyprobe_camera_recovery_ladder 1"), std::string::npos);

    const auto probes = get_json(client, "/api/v1/probes");
    ASSERT_TRUE(probes && !probes->is_discarded());
    int ok = 0;
    for (const auto& p : (*probes)["probes"]) {
        EXPECT_EQ(p["camera"]["backend"], "gphoto2") << p.dump(2);
        EXPECT_EQ(p["simulated"], false);
        if (p["status"] == "ok") {
            ++ok;
            EXPECT_GE(p["frame_count"].get<int>(), 1);
            EXPECT_GT(p["sun"]["elevation_deg"].get<double>(), 20.0);  // a morning sun, as at the site now
            auto exr = client.Get(p["exr"]["url"].get<std::string>());
            ASSERT_TRUE(exr);
            EXPECT_EQ(exr->status, 200);
            EXPECT_EQ(exr->body.size(), p["exr"]["bytes"].get<std::size_t>());
        }
    }
    EXPECT_GE(ok, 3) << probes->dump(2) << d.log();

    // Every frame the daemon took came from the emulator and none was left on its card.
    const auto stats = emu.stats();
    EXPECT_GE(stats.captures, ok);
    EXPECT_LE(stats.objects_on_card, 1);  // at most the frame of a probe in flight

    d.signal(SIGTERM);
    const auto code = d.wait_exit(10s);
    ASSERT_TRUE(code) << "skyprobed did not stop within 10 s of SIGTERM\n" << d.log();
    EXPECT_EQ(*code, 0) << d.log();
    emu.stop();
}

}  // namespace
}  // namespace skyprobe::test
