// kill -9 at random moments while probes are being stored: the catalog must stay healthy, every
// row must point at a complete file with the recorded checksum, and every probe the child saw
// stored must still be there (at most the one in progress is lost).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <random>
#include <set>

#include "skyprobe/storage/archive.hpp"
#include "storage/probe_fixture.hpp"

namespace skyprobe {
namespace {

using test::make_probe;
using test::TempDir;
using test::utc;

// The child: store probes with unique start times forever, reporting each stored probe's start
// (ns) on the pipe once store_probe has returned.
[[noreturn]] void store_forever(const std::filesystem::path& data_dir, int generation, int report_fd) {
    try {
        ArchiveOptions o;
        o.data_dir = data_dir;
        o.min_free_bytes = 0;
        o.keep_raw_days = 1;
        Archive archive(o);
        const std::vector<RawFrame> raws = {test::make_raw(0), test::make_raw(1), test::make_raw(2)};
        const UtcTime base = utc("2026-12-13T00:00:00Z") + std::chrono::hours(generation);
        for (int i = 0;; ++i) {
            const Probe probe = make_probe(base + std::chrono::seconds(i), 96, 64);
            archive.store_probe(probe, &raws);
            const std::int64_t ns = probe.metadata.capture_start.time_since_epoch().count();
            if (::write(report_fd, &ns, sizeof ns) != static_cast<ssize_t>(sizeof ns)) ::_exit(3);
        }
    } catch (...) {
        ::_exit(2);
    }
}

TEST(CrashSafety, KillDashNineWhileStoringNeverCorruptsTheArchive) {
    TempDir dir;
    const auto data_dir = dir.path() / "data";
    std::mt19937 rng(20261213);
    std::uniform_int_distribution<int> delay_us(0, 60'000);
    std::set<std::int64_t> reported;
    constexpr int kKills = 20;
    for (int generation = 0; generation < kKills; ++generation) {
        int fds[2];
        ASSERT_EQ(::pipe(fds), 0);
        std::fflush(nullptr);  // or the child would flush the parent's buffered output again
        const pid_t child = ::fork();
        ASSERT_GE(child, 0);
        if (child == 0) {
            ::close(fds[0]);
            store_forever(data_dir, generation, fds[1]);
        }
        ::close(fds[1]);
        // Most kills land while probes are being stored (after the first one is in); every fourth
        // may land during start-up recovery instead.
        if (generation % 4 != 3) {
            std::int64_t first = 0;
            if (::read(fds[0], &first, sizeof first) == static_cast<ssize_t>(sizeof first)) reported.insert(first);
        }
        ::usleep(static_cast<useconds_t>(delay_us(rng)));
        ASSERT_EQ(::kill(child, SIGKILL), 0);
        int status = 0;
        ASSERT_EQ(::waitpid(child, &status, 0), child);
        ASSERT_TRUE(WIFSIGNALED(status)) << "child exited early with status " << WEXITSTATUS(status);
        std::int64_t ns = 0;
        while (::read(fds[0], &ns, sizeof ns) == static_cast<ssize_t>(sizeof ns)) reported.insert(ns);
        ::close(fds[0]);
    }

    ArchiveOptions o;
    o.data_dir = data_dir;
    o.min_free_bytes = 0;
    o.keep_raw_days = 1;
    Archive archive(o);
    EXPECT_EQ(archive.catalog().quick_check(), "ok");
    EXPECT_FALSE(archive.recovery_report().catalog_was_corrupt);
    const auto rows = archive.catalog().all_probes();
    std::set<std::int64_t> stored;
    for (const auto& row : rows) {
        stored.insert(row.capture_start.time_since_epoch().count());
        EXPECT_EQ(row.status, ProbeStatus::ok) << row.exr_path;
        EXPECT_TRUE(archive.verify_checksum(row)) << row.exr_path;
        EXPECT_TRUE(std::filesystem::exists(archive.data_dir() / row.jpeg_path)) << row.jpeg_path;
        const auto full = archive.catalog().by_id(row.id);
        ASSERT_TRUE(full);
        for (const auto& f : full->frames) {
            if (f.raw_path) {
                EXPECT_TRUE(std::filesystem::exists(archive.data_dir() / *f.raw_path)) << *f.raw_path;
            }
        }
    }
    for (const auto ns : reported) EXPECT_TRUE(stored.count(ns)) << "a probe reported stored was lost: " << ns;
    // Each kill loses at most the probe in progress; here none may be lost that was reported.
    EXPECT_GE(rows.size(), reported.size());
    EXPECT_GT(reported.size(), 0U);
    for (const auto& f : test::files_under(archive.data_dir() / "probes"))
        EXPECT_EQ(f.filename().string().find(".tmp"), std::string::npos) << f;
    RecordProperty("probes_reported", static_cast<int>(reported.size()));
    RecordProperty("probes_in_catalog", static_cast<int>(rows.size()));
}

}  // namespace
}  // namespace skyprobe
