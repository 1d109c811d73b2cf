// kill -9 of the real skyprobed at random moments while it captures on the simulator at a sped
// clock and HTTP clients download: after each restart the archive is consistent (integrity,
// every row's file with its checksum, every EXR catalogued, no temporary file), every probe the
// log reported stored survives, and at most the probes in flight are lost (counted).
#include <httplib.h>

#include <atomic>
#include <random>
#include <regex>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/archive_checks.hpp"
#include "daemon/daemon_test_support.hpp"
#include "reliability/reliability_support.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;

std::size_t count_of(const std::string& text, const std::string& what) {
    std::size_t n = 0;
    for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
}

TEST(Reliability, RandomKillsWhileCapturingAndDownloadingLoseOnlyProbesInFlight) {
    const long kills = reliability::run_size("SKYPROBE_RELIABILITY_KILLS", 30);
    const unsigned seed = static_cast<unsigned>(reliability::run_size("SKYPROBE_RELIABILITY_SEED", 1));
    TempDir dir("kills");
    // After dawn at 120x with modern timings: a probe every 0.5 s of real time. Each run starts
    // ten clock minutes after the previous one, as a restarted daemon finds the day moved on.
    DaemonConfig c = simulator_config(dir.path / "data", std::chrono::seconds(-600), 120.0);
    const UtcTime first_start = *c.clock.start;
    const fs::path config = dir.path / "skyprobed.json";

    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> delay_ms(200, 1500);
    std::int64_t rows = 0;
    std::size_t stored_total = 0;
    std::size_t in_flight_lost = 0;
    std::size_t downloads = 0;
    for (long round = 0; round < kills; ++round) {
        const fs::path log = dir.path / ("run" + std::to_string(round) + ".log");
        c.clock.start = first_start + std::chrono::minutes(10 * round);
        write_text(config, to_json(c).dump(2));
        {
            Daemon d({"--config", config.string()}, log);
            ASSERT_TRUE(wait_for([&] { return d.port().has_value(); }, 30s)) << d.log();
            const int port = *d.port();
            std::atomic<bool> stop{false};
            std::atomic<std::size_t> fetched{0};
            std::thread client([&] {
                httplib::Client http("127.0.0.1", port);
                http.set_read_timeout(2, 0);
                http.set_connection_timeout(1, 0);
                while (!stop) {
                    if (auto r = http.Get("/api/v1/probes/latest.exr"); r && r->status == 200) ++fetched;
                    std::this_thread::sleep_for(20ms);
                }
            });
            std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
            d.signal(SIGKILL);
            ASSERT_TRUE(d.wait_exit(5s));
            stop = true;
            client.join();
            downloads += fetched;
        }
        const std::string text = read_text(log);
        // Every probe this run reported stored (its row committed) must be there after the restart.
        std::vector<std::string> stored;
        static const std::regex stored_re(R"(event=probe_stored id=\d+ path=(\S+))");
        for (auto it = std::sregex_iterator(text.begin(), text.end(), stored_re); it != std::sregex_iterator(); ++it)
            stored.push_back((*it)[1]);
        // Begun (on the camera or in the archive queue) and never stored: the probes in flight.
        const std::size_t begun = count_of(text, "event=probe_start ");
        in_flight_lost += begun > stored.size() ? begun - stored.size() : 0;
        stored_total += stored.size();
        std::int64_t now_rows = 0;
        expect_consistent_archive(c.storage.data_dir, &now_rows);
        {
            ArchiveOptions options;
            options.data_dir = c.storage.data_dir;
            options.min_free_bytes = 1;
            Archive archive(options);
            for (const auto& path : stored) EXPECT_TRUE(archive.catalog().by_exr_path(path)) << "lost " << path;
        }
        EXPECT_GE(now_rows, rows) << "round " << round;
        rows = now_rows;
        if (::testing::Test::HasFailure()) break;
    }
    EXPECT_GT(rows, 0);
    std::printf(
        "reliability kills=%ld probes=%lld stored_reported=%zu in_flight_lost=%zu lost_per_kill=%.2f "
        "downloads=%zu\n",
        kills, static_cast<long long>(rows), stored_total, in_flight_lost,
        static_cast<double>(in_flight_lost) / static_cast<double>(kills), downloads);
}

}  // namespace
}  // namespace skyprobe::daemon
