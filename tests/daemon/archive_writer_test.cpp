// Archiving off the capture loop: the hand-off to the writer thread, its bound (one probe waiting
// while one is written; a full queue makes the loop wait, never drops), and the drain at stop.
// Slow writes come from a gate the test opens, never from timing: every assertion holds however
// slow the machine is.
#include <httplib.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/archive_writer.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

// Writes block here until the test opens the gate.
class Gate {
public:
    void open() {
        {
            std::lock_guard lock(mutex_);
            open_ = true;
        }
        cond_.notify_all();
    }
    void pass() {
        std::unique_lock lock(mutex_);
        ++arrived_;
        cond_.notify_all();
        cond_.wait(lock, [this] { return open_; });
    }
    int arrived() const {
        std::lock_guard lock(mutex_);
        return arrived_;
    }

private:
    mutable std::mutex mutex_;
    std::condition_variable cond_;
    bool open_ = false;
    int arrived_ = 0;
};

Probe tiny_probe(int minute) {
    Probe p;
    p.width_px = 2;
    p.height_px = 2;
    p.metadata.capture_start = parse_iso8601("2026-06-21T10:00:00Z") + std::chrono::minutes(minute);
    p.metadata.capture_end = p.metadata.capture_start + 30s;
    return p;
}

ArchiveJob job(int minute) { return ArchiveJob{tiny_probe(minute), tiny_probe(minute).metadata.capture_start, 30.0}; }

// An ArchiveWriter whose store waits at the gate and records the order of what it stored.
struct GatedWriter {
    Gate gate;
    ManualClock clock{parse_iso8601("2026-06-21T10:00:00Z")};
    std::mutex mutex;
    std::vector<UtcTime> stored;  // capture starts, in the order the writer finished them
    ArchiveWriter writer{[this](const Probe& probe) {
                             gate.pass();
                             StoreOutcome o;
                             o.status = StoreStatus::stored;
                             std::lock_guard lock(mutex);
                             stored.push_back(probe.metadata.capture_start);
                             return o;
                         },
                         [](const ArchiveJob&, const StoreOutcome&, double) {}, clock, 1};
    std::size_t stored_count() {
        std::lock_guard lock(mutex);
        return stored.size();
    }
};

TEST(ArchiveWriter, SubmitReturnsWhileAWriteIsInProgress) {
    GatedWriter w;
    EXPECT_EQ(w.writer.submit(job(1)), Handoff::queued);
    ASSERT_TRUE(wait_for([&] { return w.gate.arrived() == 1; }, 10s));  // the writer is inside write 1
    // The loop hands over the next probe while the first is still being written: no wait.
    EXPECT_EQ(w.writer.submit(job(2)), Handoff::queued);
    ArchiveQueueStats s = w.writer.stats();
    EXPECT_TRUE(s.writing);
    ASSERT_TRUE(s.writing_since.has_value());
    EXPECT_EQ(s.waiting, 1u);
    EXPECT_EQ(s.handed_off, 2u);
    EXPECT_EQ(s.written, 0u);
    EXPECT_EQ(s.backlog_waits, 0u);
    EXPECT_EQ(w.stored_count(), 0u);

    w.gate.open();
    ASSERT_TRUE(w.writer.wait_until_idle(10s));
    s = w.writer.stats();
    EXPECT_EQ(s.written, 2u);
    EXPECT_FALSE(s.writing);
    EXPECT_EQ(s.waiting, 0u);
    ASSERT_EQ(w.stored_count(), 2u);
    EXPECT_LT(w.stored[0], w.stored[1]);  // in capture order
}

TEST(ArchiveWriter, AFullQueueMakesTheLoopWaitAndNeverDrops) {
    GatedWriter w;
    ASSERT_EQ(w.writer.submit(job(1)), Handoff::queued);
    ASSERT_TRUE(wait_for([&] { return w.gate.arrived() == 1; }, 10s));
    ASSERT_EQ(w.writer.submit(job(2)), Handoff::queued);  // the one waiting slot

    std::atomic<bool> returned{false};
    Handoff third = Handoff::refused_closing;
    std::thread loop([&] {
        third = w.writer.submit(job(3));
        returned = true;
    });
    ASSERT_TRUE(wait_for([&] { return w.writer.stats().backlog_waits == 1; }, 10s));
    // Room frees only when write 1 finishes, and the gate holds it: the submit is still waiting.
    EXPECT_FALSE(returned.load());
    EXPECT_EQ(w.writer.stats().waiting, 1u);
    EXPECT_EQ(w.writer.stats().handed_off, 2u);

    w.gate.open();
    loop.join();
    EXPECT_EQ(third, Handoff::queued_after_backlog);
    ASSERT_TRUE(w.writer.wait_until_idle(10s));
    const ArchiveQueueStats s = w.writer.stats();
    EXPECT_EQ(s.written, 3u);
    EXPECT_EQ(s.abandoned, 0u);
    EXPECT_EQ(w.stored_count(), 3u);
}

TEST(ArchiveWriter, CloseFinishesTheWriteInProgressAndAbandonsWhatTheBudgetDoesNotReach) {
    GatedWriter w;
    ASSERT_EQ(w.writer.submit(job(1)), Handoff::queued);
    ASSERT_TRUE(wait_for([&] { return w.gate.arrived() == 1; }, 10s));
    ASSERT_EQ(w.writer.submit(job(2)), Handoff::queued);
    Handoff third = Handoff::queued;
    std::thread loop([&] { third = w.writer.submit(job(3)); });
    ASSERT_TRUE(wait_for([&] { return w.writer.stats().backlog_waits == 1; }, 10s));

    DrainReport report;
    std::atomic<bool> closed{false};
    std::thread stopper([&] {
        report = w.writer.close(0ms);  // no budget: only the write in progress is finished
        closed = true;
    });
    loop.join();  // close() releases the loop waiting at the bound at once
    EXPECT_EQ(third, Handoff::refused_closing);
    ASSERT_TRUE(wait_for([&] { return w.writer.stats().closing; }, 10s));
    EXPECT_FALSE(closed.load());  // write 1 is still at the gate: close waits for it
    EXPECT_EQ(w.writer.submit(job(4)), Handoff::refused_closing);

    w.gate.open();
    stopper.join();
    EXPECT_EQ(report.written, 1);
    EXPECT_EQ(report.abandoned, 1);
    ASSERT_EQ(w.stored_count(), 1u);
    EXPECT_EQ(w.stored[0], tiny_probe(1).metadata.capture_start);
    const ArchiveQueueStats s = w.writer.stats();
    EXPECT_EQ(s.abandoned, 3u);  // 2 at the drain, 3 and 4 refused
    EXPECT_EQ(s.waiting, 0u);
    EXPECT_EQ(w.writer.close(0ms).written, 0);  // idempotent
}

TEST(ArchiveWriter, CloseWritesTheWaitingProbeWithinTheBudget) {
    GatedWriter w;
    ASSERT_EQ(w.writer.submit(job(1)), Handoff::queued);
    ASSERT_TRUE(wait_for([&] { return w.gate.arrived() == 1; }, 10s));
    ASSERT_EQ(w.writer.submit(job(2)), Handoff::queued);
    DrainReport report;
    std::thread stopper([&] { report = w.writer.close(60s); });
    ASSERT_TRUE(wait_for([&] { return w.writer.stats().closing; }, 10s));
    w.gate.open();
    stopper.join();
    EXPECT_EQ(report.written, 2);
    EXPECT_EQ(report.abandoned, 0);
    EXPECT_EQ(w.stored_count(), 2u);
}

TEST(ArchiveWriter, RejectsAZeroBound) {
    ManualClock clock(parse_iso8601("2026-06-21T10:00:00Z"));
    EXPECT_THROW(ArchiveWriter([](const Probe&) { return StoreOutcome{}; }, {}, clock, 0), std::invalid_argument);
}

// The real storage seam with a gate in front of every EXR write.
class GatedDisk final : public StorageIo {
public:
    Gate gate;
    void write_exr(const Probe& probe, const fs::path& path) override {
        gate.pass();
        real_->write_exr(probe, path);
    }
    void write_file_atomic(const fs::path& path, const std::vector<unsigned char>& bytes) override {
        real_->write_file_atomic(path, bytes);
    }
    void remove_file(const fs::path& path) override { real_->remove_file(path); }

private:
    std::shared_ptr<StorageIo> real_ = make_posix_storage_io();
};

double metric_value(const std::string& text, const std::string& series) {
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind(series + " ", 0) == 0) return std::stod(line.substr(series.size() + 1));
    }
    return -1.0;
}

int exr_files_under(const fs::path& dir) {
    int n = 0;
    if (!fs::exists(dir / "probes")) return 0;
    for (const auto& e : fs::recursive_directory_iterator(dir / "probes")) {
        if (e.is_regular_file() && e.path().extension() == ".exr") ++n;
    }
    return n;
}

TEST(ServiceArchive, TheLoopKeepsCapturingWhileAWriteIsSlowAndWaitsOnlyAtTheBound) {
    TempDir dir("writer");
    auto disk = std::make_shared<GatedDisk>();
    ServiceOptions options;
    options.config = simulator_config(dir.path / "data", 10s);
    options.storage_io = disk;
    Service service(std::move(options));
    service.start();
    httplib::Client c("127.0.0.1", service.http_port());
    c.set_read_timeout(10, 0);

    // Probe 1 is stuck in its EXR write; the loop still captures probe 2 (handed over, waiting) and
    // probe 3, which finds the queue full: the loop waits there, logged and counted.
    ASSERT_TRUE(wait_for([&] { return service.status().archive_queue.backlog_waits >= 1; }, 60s))
        << json(service.status().archive_queue.handed_off).dump();
    ServiceStatus s = service.status();
    EXPECT_EQ(disk->gate.arrived(), 1);
    EXPECT_TRUE(s.archive_queue.writing);
    EXPECT_EQ(s.archive_queue.waiting, 1u);
    EXPECT_EQ(s.archive_queue.handed_off, 2u);
    EXPECT_EQ(s.archive_queue.written, 0u);
    EXPECT_EQ(service.catalog().totals().probes, 0);  // no row before its files are durable
    EXPECT_FALSE(s.last_probe.has_value());
    EXPECT_EQ(s.probes_today, 0);
    EXPECT_EQ(service.metrics().archive_handoffs(), 2u);
    // HTTP still answers while the loop waits for the writer.
    auto r = c.Get("/api/v1/status");
    ASSERT_TRUE(r);
    const json st = json::parse(r->body);
    EXPECT_TRUE(st["archive"]["writing"].get<bool>()) << st.dump(2);
    EXPECT_EQ(st["archive"]["waiting"], 1);
    EXPECT_GE(st["archive"]["backlog_waits"].get<int>(), 1);
    EXPECT_EQ(st["archive"]["max_waiting"], 1);
    auto m = c.Get("/metrics");
    ASSERT_TRUE(m);
    EXPECT_GE(metric_value(m->body, "skyprobe_archive_backlog_total"), 1.0) << m->body;
    EXPECT_EQ(metric_value(m->body, "skyprobe_archive_writing"), 1.0);
    EXPECT_EQ(metric_value(m->body, "skyprobe_archive_queue_waiting"), 1.0);
    EXPECT_EQ(c.Get("/api/v1/probes/latest")->status, 404);

    // The writer catches up: every probe handed over is archived, none dropped, and the status
    // follows the committed rows.
    disk->gate.open();
    ASSERT_TRUE(wait_for([&] { return service.catalog().totals().probes >= 3; }, 60s));
    s = service.status();
    ASSERT_TRUE(s.last_probe.has_value());
    EXPECT_GE(s.probes_today, 3);
    EXPECT_EQ(s.archive_queue.abandoned, 0u);
    const json latest = json::parse(c.Get("/api/v1/probes/latest")->body);
    EXPECT_TRUE(service.catalog().by_id(latest["id"].get<std::int64_t>()).has_value());  // a committed row
    m = c.Get("/metrics");
    EXPECT_GE(metric_value(m->body, "skyprobe_archive_write_seconds_count"), 3.0) << m->body;
    EXPECT_GE(metric_value(m->body, "skyprobe_service_overhead_seconds_count"), 3.0) << m->body;
    service.stop();
}

TEST(ServiceArchive, StopFinishesTheProbeBeingWrittenAndAbandonsTheOneWaiting) {
    TempDir dir("drain");
    auto disk = std::make_shared<GatedDisk>();
    ServiceOptions options;
    options.config = simulator_config(dir.path / "data", 10s);
    options.storage_io = disk;
    options.archive_drain_budget = 0ms;  // deterministic: nothing beyond the write in progress
    auto service = std::make_unique<Service>(std::move(options));
    service->start();
    ASSERT_TRUE(wait_for(
        [&] {
            const auto q = service->status().archive_queue;
            return q.writing && q.waiting == 1;
        },
        60s));

    std::thread stopper([&] { service->stop(); });
    // stop() waits for the write in progress (never half-records it) until the gate opens.
    ASSERT_TRUE(wait_for([&] { return service->status().archive_queue.closing; }, 10s));
    EXPECT_EQ(service->catalog().totals().probes, 0);
    disk->gate.open();
    stopper.join();
    EXPECT_EQ(service->catalog().totals().probes, 1);
    EXPECT_GE(service->status().archive_queue.abandoned, 1u);
    service.reset();  // releases the archive lock

    // Exactly the finished probe is on disk and in the catalog: the abandoned one left nothing,
    // and a restart has nothing to repair.
    EXPECT_EQ(exr_files_under(dir.path / "data"), 1);
    ArchiveOptions reopen;
    reopen.data_dir = dir.path / "data";
    reopen.min_free_bytes = 1;
    Archive archive(reopen);
    EXPECT_FALSE(archive.recovery_report().repaired_anything());
    ASSERT_EQ(archive.catalog().totals().probes, 1);
    EXPECT_TRUE(archive.verify_checksum(*archive.catalog().latest()));
}

}  // namespace
}  // namespace skyprobe::daemon
