// Camera chaos: skyprobed on the gphoto2 backend (real libgphoto2) against the PTP/IP emulator,
// with faults drawn at random from every kind the emulator has, plus the camera vanishing (the
// emulator gone, then back on the same port). Every fault must end recovered (probes resume after
// it) and the archive must never hold a half-recorded probe; the share of slots captured is
// reported. A real camera runs in real time, so the CI run is a minute of 2 s slots;
// bench/reliability.sh raises the length (SKYPROBE_RELIABILITY_CHAOS_S) and the vanishing time
// (SKYPROBE_RELIABILITY_VANISH_S).
#include <httplib.h>

#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/archive_checks.hpp"
#include "daemon_on_emulator.hpp"
#include "reliability/reliability_support.hpp"

namespace skyprobe::test {
namespace {

using namespace skyprobe::daemon::testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

// The probes the daemon's archive writer has written since it started.
int stored_probes(httplib::Client& client) {
    const auto r = client.Get("/api/v1/status");
    if (!r || r->status != 200) return -1;
    const json s = json::parse(r->body, nullptr, false);
    if (s.is_discarded() || !s.contains("archive")) return -1;
    return s["archive"].value("written", -1);
}

TEST(CameraChaos, EveryRandomFaultAndVanishingCameraEndsRecoveredWithNoHalfRecordedProbe) {
    const long run_s = reliability::run_size("SKYPROBE_RELIABILITY_CHAOS_S", 60);
    const long vanish_s = reliability::run_size("SKYPROBE_RELIABILITY_VANISH_S", 6);
    const unsigned seed = static_cast<unsigned>(reliability::run_size("SKYPROBE_RELIABILITY_SEED", 1));
    TempDir dir("camera-chaos");
    auto clock = make_system_clock();
    const EmulatedSky sky = emulated_sky(dir.path, *clock, 10.0, 160, 120);
    emulator::EmulatorOptions emu_options = fast_emulator_options();
    auto emu = std::make_unique<emulator::PtpIpEmulator>(emu_options,
                                                          emulator::simulator_source(*sky.simulator, *clock));
    emu->start();
    emu_options.port = emu->port();  // a camera that comes back comes back at the same address
    DaemonConfig c;
    const fs::path config = write_gphoto2_daemon_config(dir.path, sky, emu->gphoto2_port(), &c);
    temporary_home();
    Daemon d({"--config", config.string()}, dir.path / "skyprobed.log");
    ASSERT_TRUE(wait_for([&] { return d.port().has_value(); }, 10s)) << d.log();
    httplib::Client client("127.0.0.1", *d.port());
    client.set_read_timeout(5, 0);
    ASSERT_TRUE(wait_for([&] { return stored_probes(client) >= 1; }, 30s, 100ms)) << d.log();

    // The fault kinds, and "vanish" for the camera switched off.
    std::vector<std::string> kinds;
    for (const auto f : emulator::all_faults()) kinds.emplace_back(emulator::to_string(f));
    kinds.emplace_back("vanish");
    std::mt19937 rng(seed);
    std::map<std::string, int> drawn, recovered;
    const int first_probes = stored_probes(client);
    const auto began = std::chrono::steady_clock::now();
    const auto run_for = std::chrono::seconds(run_s);
    while (std::chrono::steady_clock::now() - began < run_for) {
        const std::string kind = kinds[std::uniform_int_distribution<std::size_t>(0, kinds.size() - 1)(rng)];
        ++drawn[kind];
        const int before = stored_probes(client);
        if (kind == "vanish") {
            emu->stop();
            emu.reset();
            std::this_thread::sleep_for(std::chrono::seconds(vanish_s));
            emu = std::make_unique<emulator::PtpIpEmulator>(emu_options, emulator::simulator_source(*sky.simulator, *clock));
            emu->start();
        } else {
            emu->inject(emulator::parse_fault(kind), 1);
        }
        // Recovered: a probe stored after the fault, within the ladder's backoff and a few slots.
        if (wait_for([&] { return stored_probes(client) > before; }, 45s, 200ms)) {
            ++recovered[kind];
        } else {
            ADD_FAILURE() << "no probe within 45 s after " << kind << "\n" << d.log();
        }
        emu->clear_faults();  // a fault whose occasion never came does not linger into the next
    }
    const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
    const int probes = stored_probes(client) - first_probes;

    const auto status = client.Get("/api/v1/status");
    ASSERT_TRUE(status);
    const json s = json::parse(status->body);
    EXPECT_EQ(s["camera"]["connected"], true) << s.dump(2);
    d.signal(SIGTERM);
    const auto code = d.wait_exit(15s);
    ASSERT_TRUE(code) << d.log();
    EXPECT_EQ(*code, 0) << d.log();
    emu->stop();

    std::int64_t rows = 0;
    expect_consistent_archive(c.storage.data_dir, &rows);  // nothing half-recorded
    std::string outcome;
    int faults = 0, mended = 0;
    for (const auto& [kind, n] : drawn) {
        outcome += (outcome.empty() ? "" : ",") + kind + ":" + std::to_string(recovered[kind]) + "/" + std::to_string(n);
        faults += n;
        mended += recovered[kind];
    }
    const double slots = elapsed_s / c.schedule.interval_s;
    std::printf("reliability camera_chaos seed=%u seconds=%.0f faults=%d recovered=%d by_kind=%s probes=%d "
                "slots=%.0f captured_share=%.2f vanish_s=%ld\n",
                seed, elapsed_s, faults, mended, outcome.c_str(), probes, slots, probes / slots, vanish_s);
    EXPECT_EQ(mended, faults);
}

}  // namespace
}  // namespace skyprobe::test
