// I/O faults injected at the syscall: skyprobed runs with an LD_PRELOAD library of our own
// (shim/io_fault_shim.cpp) that makes open, write, fsync and rename of the archive's probe files
// fail with ENOSPC, then EIO, while the daemon captures. It must degrade with the cause in the
// status and /metrics, lose nothing already committed, and recover by itself when the fault stops.
#include <httplib.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/archive_checks.hpp"
#include "daemon/daemon_test_support.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

struct Seen {
    std::int64_t probes = -1;  // catalog rows, from /metrics
    std::vector<std::string> degraded_reasons;
    std::string metrics;
};

Seen look(int port) {
    Seen s;
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(5, 0);
    if (auto r = c.Get("/api/v1/status"); r && r->status == 200) {
        const json j = json::parse(r->body, nullptr, false);
        if (j.is_object()) s.degraded_reasons = j["degraded_reasons"].get<std::vector<std::string>>();
    }
    if (auto r = c.Get("/metrics"); r && r->status == 200) {
        s.metrics = r->body;
        const auto at = r->body.find("\nskyprobe_catalog_probes ");
        if (at != std::string::npos) s.probes = std::stoll(r->body.substr(at + 25));
    }
    return s;
}

bool has(const std::vector<std::string>& v, const std::string& x) {
    return std::find(v.begin(), v.end(), x) != v.end();
}

TEST(Reliability, IoFaultsAtTheSyscallDegradeAndRecoverWithoutLoss) {
    TempDir dir("iofault");
    DaemonConfig c = simulator_config(dir.path / "data", std::chrono::seconds(-600), 120.0);
    const fs::path config = dir.path / "skyprobed.json";
    write_text(config, to_json(c).dump(2));
    const fs::path control = dir.path / "fault";
    write_text(control, "off");
    Daemon d({"--config", config.string()}, dir.path / "run.log",
             {std::string("LD_PRELOAD=") + SKYPROBE_IO_FAULT_SHIM, "SKYPROBE_FAULT_CONTROL=" + control.string(),
              "SKYPROBE_FAULT_PREFIX=" + (c.storage.data_dir / "probes").string()});
    ASSERT_TRUE(wait_for([&] { return d.port().has_value(); }, 30s)) << d.log();
    const int port = *d.port();
    ASSERT_TRUE(wait_for([&] { return look(port).probes >= 2; }, 60s)) << d.log();

    struct Fault {
        const char* name;
        const char* reason;  // in degraded_reasons while it lasts
    };
    std::int64_t committed = 0;
    for (const Fault& fault : {Fault{"ENOSPC", "disk_full"}, Fault{"EIO", "storage_error"}}) {
        write_text(control, fault.name);
        ASSERT_TRUE(wait_for([&] { return has(look(port).degraded_reasons, fault.reason); }, 30s)) << fault.name << "\n"
                                                                                                   << d.log();
        const Seen during = look(port);
        EXPECT_NE(during.metrics.find("\nskyprobe_degraded 1"), std::string::npos) << fault.name;
        committed = during.probes;
        // While the fault lasts nothing new is committed, and nothing committed goes.
        std::this_thread::sleep_for(1500ms);
        EXPECT_EQ(look(port).probes, committed) << fault.name;

        write_text(control, "off");
        ASSERT_TRUE(wait_for(
            [&] {
                const Seen s = look(port);
                return s.probes > committed && s.degraded_reasons.empty();
            },
            30s))
            << fault.name << " did not recover\n"
            << d.log();
        EXPECT_NE(look(port).metrics.find("\nskyprobe_degraded 0"), std::string::npos) << fault.name;
    }
    d.signal(SIGTERM);
    ASSERT_EQ(d.wait_exit(20s).value_or(-1), 0) << d.log();
    std::int64_t rows = 0;
    expect_consistent_archive(c.storage.data_dir, &rows);
    EXPECT_GT(rows, committed);
    std::printf("reliability io_faults injected=2 recovered=2 probes=%lld\n", static_cast<long long>(rows));
}

}  // namespace
}  // namespace skyprobe::daemon
