#include "skyprobe/storage/archive.hpp"

#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <fstream>
#include <cstring>

#include <unistd.h>

#include <sqlite3.h>

#include "skyprobe/capture/raw_io.hpp"
#include "storage/probe_fixture.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;
using test::FaultyIo;
using test::files_under;
using test::make_probe;
using test::make_raw;
using test::SimulatedDisk;
using test::TempDir;
using test::utc;

ArchiveOptions options_for(const TempDir& dir, std::shared_ptr<SimulatedDisk> disk = nullptr) {
    ArchiveOptions o;
    o.data_dir = dir.path() / "data";
    o.min_free_bytes = 0;
    o.free_space = disk ? disk : std::make_shared<SimulatedDisk>();
    return o;
}

TEST(Archive, StoresFilesByUtcDateThenTheRow) {
    TempDir dir;
    Archive a(options_for(dir));
    const Probe probe = make_probe(utc("2026-12-13T10:15:00Z"));
    const ProbeRow row = a.store_probe(probe);
    EXPECT_EQ(row.exr_path, "probes/2026/12/13/20261213T101500Z.exr");
    EXPECT_EQ(row.jpeg_path, "probes/2026/12/13/20261213T101500Z.jpg");
    EXPECT_TRUE(fs::exists(a.data_dir() / row.exr_path));
    EXPECT_TRUE(fs::exists(a.data_dir() / row.jpeg_path));
    EXPECT_EQ(row.exr_byte_size, fs::file_size(a.data_dir() / row.exr_path));
    EXPECT_EQ(row.exr_sha256.size(), 64U);
    EXPECT_TRUE(a.verify_checksum(row));

    const auto back = a.catalog().by_id(row.id);
    ASSERT_TRUE(back);
    EXPECT_EQ(back->capture_start, probe.metadata.capture_start);
    EXPECT_EQ(back->frame_count, 3);
    EXPECT_EQ(back->frames.size(), 3U);
    EXPECT_TRUE(back->simulated);
    EXPECT_EQ(back->camera_backend, "sim");
    EXPECT_DOUBLE_EQ(back->sun_elevation_deg, 25.0);
    EXPECT_EQ(back->motion_dropped_samples, 3U);
    EXPECT_EQ(back->flags, std::vector<std::string>{"sun_clipped"});
    EXPECT_EQ(back->frames[1].reason, "saturated");

    // The EXR is a real probe file carrying the metadata.
    const Probe read = read_probe_exr(a.data_dir() / row.exr_path);
    EXPECT_EQ(read.width_px, probe.width_px);
    EXPECT_EQ(read.metadata.capture_start, probe.metadata.capture_start);

    // A second probe in the same second gets its own name.
    const ProbeRow twin = a.store_probe(probe);
    EXPECT_EQ(twin.exr_path, "probes/2026/12/13/20261213T101500Z-1.exr");
    EXPECT_EQ(a.catalog().totals().probes, 2);
}

TEST(Archive, PreviewIsASmallSrgbJpeg) {
    TempDir dir;
    Archive a(options_for(dir));
    const ProbeRow row = a.store_probe(make_probe(utc("2026-12-13T10:15:00Z"), 1024, 768));
    auto in = OIIO::ImageInput::open((a.data_dir() / row.jpeg_path).string());
    ASSERT_TRUE(in);
    const auto& spec = in->spec();
    EXPECT_EQ(spec.width, 512);
    EXPECT_EQ(spec.height, 384);
    EXPECT_EQ(spec.nchannels, 3);
    std::vector<unsigned char> pixels(static_cast<std::size_t>(spec.width * spec.height * 3));
    ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, pixels.data()));
    auto at = [&](int x, int y, int c) { return pixels[static_cast<std::size_t>((y * spec.width + x) * 3 + c)]; };
    EXPECT_LT(at(2, 2, 1), 10);         // outside the image circle: black
    EXPECT_GT(at(256, 300, 1), 40);     // sky: mid-grey, neither black nor clipped
    EXPECT_LT(at(256, 300, 1), 250);
    EXPECT_EQ(row.jpeg_byte_size, fs::file_size(a.data_dir() / row.jpeg_path));
}

TEST(Archive, KeepsRawsOnlyWhenConfigured) {
    TempDir dir;
    const std::vector<RawFrame> raws = {make_raw(0), make_raw(1), make_raw(2)};
    {
        Archive a(options_for(dir));
        const ProbeRow row = a.store_probe(make_probe(utc("2026-12-13T10:15:00Z")), &raws);
        EXPECT_TRUE(files_under(a.data_dir() / "raws").empty());
        EXPECT_FALSE(a.catalog().by_id(row.id)->frames[0].raw_path);
    }
    auto o = options_for(dir);
    o.keep_raw_days = 3;
    Archive a(o);
    const ProbeRow row = a.store_probe(make_probe(utc("2026-12-13T10:16:00Z")), &raws);
    const auto frames = a.catalog().by_id(row.id)->frames;
    ASSERT_EQ(frames.size(), 3U);
    EXPECT_EQ(frames[2].raw_path, "raws/2026/12/13/20261213T101600Z-f2.dng");
    const RawFrame back = read_raw(a.data_dir() / *frames[2].raw_path);
    EXPECT_EQ(back.cfa_dn, raws[2].cfa_dn);
    EXPECT_GT(a.catalog().totals().raw_bytes, 0U);
}

class InjectedEnospc : public ::testing::TestWithParam<FaultyIo::Target> {};

TEST_P(InjectedEnospc, LeavesNoRowNoFileAndReportsDiskFull) {
    TempDir dir;
    auto io = std::make_shared<FaultyIo>();
    auto o = options_for(dir);
    o.io = io;
    o.keep_raw_days = 1;
    Archive a(o);
    const std::vector<RawFrame> raws = {make_raw(0), make_raw(1), make_raw(2)};
    io->fail = GetParam();
    const Probe probe = make_probe(utc("2026-12-13T10:15:00Z"));
    EXPECT_THROW(a.store_probe(probe, &raws), StorageFullError);
    EXPECT_EQ(a.catalog().totals().probes, 0);
    EXPECT_TRUE(files_under(a.data_dir() / "probes").empty());
    EXPECT_TRUE(files_under(a.data_dir() / "raws").empty());
    EXPECT_TRUE(a.health().degraded);
    EXPECT_EQ(a.health().reason, "disk_full");

    // The capture path gets a status, never an exception.
    const StoreOutcome outcome = a.try_store_probe(probe, &raws);
    EXPECT_EQ(outcome.status, StoreStatus::disk_full);
    EXPECT_NE(outcome.error.find("20261213T101500Z"), std::string::npos) << outcome.error;
    EXPECT_EQ(a.catalog().totals().probes, 0);

    // Space returns: the next probe is stored and the degraded state clears.
    io->fail = FaultyIo::Target::none;
    const StoreOutcome ok = a.try_store_probe(probe, &raws);
    EXPECT_EQ(ok.status, StoreStatus::stored) << ok.error;
    EXPECT_FALSE(a.health().degraded);
    EXPECT_EQ(a.catalog().totals().probes, 1);
}

INSTANTIATE_TEST_SUITE_P(EveryFile, InjectedEnospc,
                         ::testing::Values(FaultyIo::Target::exr, FaultyIo::Target::jpeg, FaultyIo::Target::raw));

TEST(Archive, OtherWriteErrorsAreStorageErrorsNotDiskFull) {
    TempDir dir;
    Archive a(options_for(dir));
    Probe broken = make_probe(utc("2026-12-13T10:15:00Z"));
    broken.rgb_cd_m2.resize(10);  // buffers disagree with the size
    try {
        a.store_probe(broken);
        FAIL();
    } catch (const StorageFullError&) {
        FAIL() << "not a full disk";
    } catch (const StorageError& e) {
        EXPECT_NE(std::string(e.what()).find("20261213T101500Z"), std::string::npos) << e.what();
    }
    EXPECT_EQ(a.catalog().totals().probes, 0);
    EXPECT_TRUE(files_under(a.data_dir() / "probes").empty());
    EXPECT_EQ(a.try_store_probe(broken).status, StoreStatus::failed);
}

TEST(Archive, ASecondProcessCannotOpenTheSameArchive) {
    TempDir dir;
    Archive a(options_for(dir));
    EXPECT_THROW(Archive b(options_for(dir)), StorageError);
}

TEST(Archive, RecoveryReindexesFilesWithoutRows) {
    TempDir dir;
    ProbeRow stored;
    {
        Archive a(options_for(dir));
        stored = a.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
        a.store_probe(make_probe(utc("2026-12-13T10:16:00Z")));
        a.catalog().delete_probe(stored.id);  // as if the process died before the commit
    }
    Archive a(options_for(dir));
    EXPECT_EQ(a.recovery_report().reindexed, 1);
    EXPECT_EQ(a.catalog().totals().probes, 2);
    const auto row = a.catalog().by_exr_path(stored.exr_path);
    ASSERT_TRUE(row);
    EXPECT_EQ(row->exr_sha256, stored.exr_sha256);
    EXPECT_EQ(row->capture_start, stored.capture_start);
    EXPECT_EQ(row->frame_count, stored.frame_count);
    EXPECT_EQ(row->frames.size(), 3U);
    EXPECT_EQ(row->jpeg_path, stored.jpeg_path);
    EXPECT_TRUE(row->simulated);
    // Nothing left to repair the second time.
    EXPECT_FALSE(a.recover().repaired_anything());
}

TEST(Archive, RecoveryMarksMissingFilesAndRestoresThem) {
    TempDir dir;
    ProbeRow stored;
    const fs::path saved = dir.path() / "saved.exr";
    {
        Archive a(options_for(dir));
        stored = a.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
        fs::rename(a.data_dir() / stored.exr_path, saved);
    }
    {
        Archive a(options_for(dir));
        EXPECT_EQ(a.recovery_report().marked_missing, 1);
        EXPECT_EQ(a.catalog().by_id(stored.id)->status, ProbeStatus::missing);
        EXPECT_FALSE(a.catalog().latest());
        fs::rename(saved, a.data_dir() / stored.exr_path);
        const RecoveryReport again = a.recover();
        EXPECT_EQ(again.restored, 1);
        EXPECT_EQ(a.catalog().by_id(stored.id)->status, ProbeStatus::ok);
    }
}

TEST(Archive, RecoveryRemovesTempFilesAndRebuildsPreviews) {
    TempDir dir;
    ProbeRow stored;
    {
        Archive a(options_for(dir));
        stored = a.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
        const fs::path day = (a.data_dir() / stored.exr_path).parent_path();
        std::ofstream(day / ".20261213T101600Z.exr.tmp-123-456") << "half an EXR";
        std::ofstream(day / ".20261213T101500Z.jpg.tmp.Ab12Cd") << "half a JPEG";
        fs::remove(a.data_dir() / stored.jpeg_path);
    }
    Archive a(options_for(dir));
    EXPECT_EQ(a.recovery_report().temp_files_removed, 2);
    EXPECT_EQ(a.recovery_report().previews_regenerated, 1);
    EXPECT_TRUE(fs::exists(a.data_dir() / stored.jpeg_path));
    for (const auto& f : files_under(a.data_dir() / "probes"))
        EXPECT_EQ(f.filename().string().find(".tmp"), std::string::npos) << f;
}

TEST(Archive, RecoveryReattachesRawsAndRemovesOrphans) {
    TempDir dir;
    auto o = options_for(dir);
    o.keep_raw_days = 5;
    const std::vector<RawFrame> raws = {make_raw(0), make_raw(1), make_raw(2)};
    ProbeRow stored;
    {
        Archive a(o);
        stored = a.store_probe(make_probe(utc("2026-12-13T10:15:00Z")), &raws);
        a.catalog().delete_probe(stored.id);
        std::ofstream(a.data_dir() / "raws/2026/12/13/20261213T090000Z-f0.dng") << "no probe has this";
    }
    Archive a(o);
    EXPECT_EQ(a.recovery_report().reindexed, 1);
    EXPECT_EQ(a.recovery_report().orphan_raws_removed, 1);
    const auto row = a.catalog().by_exr_path(stored.exr_path);
    ASSERT_TRUE(row);
    EXPECT_EQ(row->frames[1].raw_path, "raws/2026/12/13/20261213T101500Z-f1.dng");
    EXPECT_EQ(files_under(a.data_dir() / "raws").size(), 3U);
}

void corrupt_pages(const fs::path& db) {
    // Overwrite everything after the 100-byte header: SQLite still opens the file but its
    // b-trees are garbage.
    std::fstream f(db, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(0, std::ios::end);
    const auto size = static_cast<std::size_t>(f.tellp());
    ASSERT_GT(size, 4096U);
    f.seekp(4096);
    f << std::string(size - 4096, '\x5a');
    f.seekp(100);
    f << std::string(3996, '\x7f');
}

class CorruptCatalog : public ::testing::TestWithParam<bool> {};

TEST_P(CorruptCatalog, IsMovedAsideAndRebuiltFromTheFiles) {
    TempDir dir;
    std::vector<ProbeRow> stored;
    {
        Archive a(options_for(dir));
        for (int i = 0; i < 3; ++i)
            stored.push_back(a.store_probe(make_probe(utc("2026-12-13T10:15:00Z") + std::chrono::minutes(i))));
    }
    const fs::path db = dir.path() / "data" / kCatalogFileName;
    ASSERT_FALSE(fs::exists(fs::path(db.string() + "-wal")) && fs::file_size(fs::path(db.string() + "-wal")) > 0);
    if (GetParam()) {
        corrupt_pages(db);
    } else {
        std::ofstream(db, std::ios::trunc | std::ios::binary) << std::string(65536, '\x13');  // not a database at all
    }
    Archive a(options_for(dir));
    const RecoveryReport& r = a.recovery_report();
    EXPECT_TRUE(r.catalog_was_corrupt) << r.quick_check;
    ASSERT_TRUE(r.corrupt_catalog_moved_to);
    EXPECT_TRUE(fs::exists(*r.corrupt_catalog_moved_to));
    EXPECT_EQ(r.reindexed, 3);
    EXPECT_EQ(a.catalog().quick_check(), "ok");
    for (const auto& s : stored) {
        const auto row = a.catalog().by_exr_path(s.exr_path);
        ASSERT_TRUE(row) << s.exr_path;
        EXPECT_EQ(row->exr_sha256, s.exr_sha256);
    }
}

INSTANTIATE_TEST_SUITE_P(PagesOrHeader, CorruptCatalog, ::testing::Bool());

TEST(Retention, DeletesOldestRawsFirstThenOldestProbes) {
    TempDir dir;
    auto disk = std::make_shared<SimulatedDisk>();
    auto o = options_for(dir, disk);
    o.keep_raw_days = 365;
    o.min_free_bytes = 1'000'000;
    Archive a(o);
    const std::vector<RawFrame> raws = {make_raw(0, 256, 256), make_raw(1, 256, 256), make_raw(2, 256, 256)};
    const UtcTime t0 = utc("2026-12-13T10:00:00Z");
    std::vector<ProbeRow> rows;
    // One probe a day: the newest day is never deleted for space.
    for (int i = 0; i < 4; ++i) rows.push_back(a.store_probe(make_probe(t0 + std::chrono::days(i)), &raws));
    const std::uint64_t one_raw = a.catalog().totals().raw_bytes / 12;
    ASSERT_GT(one_raw, 100'000U);
    const UtcTime now = t0 + std::chrono::days(3) + std::chrono::hours(1);

    // Plenty of space: nothing happens.
    RetentionReport r = a.enforce_retention(now);
    EXPECT_EQ(r.raws_deleted + r.probes_deleted, 0);
    EXPECT_FALSE(r.health.degraded);

    // 4.5 raws short of the floor: five raws go, oldest first, and no probe.
    disk->capacity_bytes = disk->used_bytes(a.data_dir()) + o.min_free_bytes - (4 * one_raw + one_raw / 2);
    EXPECT_TRUE(a.health().degraded);
    r = a.enforce_retention(now);
    EXPECT_EQ(r.raws_deleted, 5);
    EXPECT_EQ(r.probes_deleted, 0);
    EXPECT_FALSE(r.health.degraded);
    auto left = a.catalog().oldest_raws(100);
    ASSERT_EQ(left.size(), 7U);
    EXPECT_EQ(left.front().probe_id, rows[1].id);
    EXPECT_EQ(left.front().frame_index, 2);
    EXPECT_EQ(a.catalog().totals().probes, 4);

    // Short by more than all remaining raws: every raw goes, then the oldest probe.
    disk->capacity_bytes = disk->used_bytes(a.data_dir()) + o.min_free_bytes - (7 * one_raw + 1);
    r = a.enforce_retention(now);
    EXPECT_EQ(r.raws_deleted, 7);
    EXPECT_GE(r.probes_deleted, 1);
    EXPECT_FALSE(r.health.degraded);
    EXPECT_FALSE(a.catalog().by_id(rows[0].id));
    EXPECT_TRUE(a.catalog().by_id(rows[3].id));
    EXPECT_FALSE(fs::exists(a.data_dir() / rows[0].exr_path));
    EXPECT_FALSE(fs::exists(a.data_dir() / rows[0].jpeg_path));

    // A disk too small for the floor whatever is deleted: degraded, reported, no exception, and
    // nothing deleted, since deleting could not restore the floor.
    const auto probes_before = a.catalog().totals().probes;
    disk->capacity_bytes = 10;
    r = a.enforce_retention(now);
    EXPECT_TRUE(r.health.degraded);
    EXPECT_EQ(r.health.reason, "disk_full");
    EXPECT_EQ(r.probes_deleted, 0);
    EXPECT_EQ(a.catalog().totals().probes, probes_before);
    const StoreOutcome outcome = a.try_store_probe(make_probe(t0 + std::chrono::minutes(10)));
    EXPECT_TRUE(outcome.status == StoreStatus::stored || outcome.status == StoreStatus::disk_full);
    EXPECT_TRUE(a.health().degraded);

    // Space returns: healthy again.
    disk->capacity_bytes = 1ULL << 40;
    EXPECT_EQ(a.try_store_probe(make_probe(t0 + std::chrono::minutes(11))).status, StoreStatus::stored);
    EXPECT_FALSE(a.health().degraded);
}

TEST(Retention, AgeLimitsForRawsAndProbes) {
    TempDir dir;
    auto o = options_for(dir);
    o.keep_raw_days = 1;
    o.max_age_days = 2;
    Archive a(o);
    const std::vector<RawFrame> raws = {make_raw(0), make_raw(1), make_raw(2)};
    const UtcTime now = utc("2026-12-13T12:00:00Z");
    const auto old_probe = a.store_probe(make_probe(now - std::chrono::hours(72)), &raws);
    const auto middle = a.store_probe(make_probe(now - std::chrono::hours(36)), &raws);
    const auto fresh = a.store_probe(make_probe(now - std::chrono::hours(1)), &raws);
    const RetentionReport r = a.enforce_retention(now);
    EXPECT_EQ(r.probes_deleted, 1);
    EXPECT_EQ(r.raws_deleted, 6);  // the old probe's and the middle one's
    EXPECT_FALSE(a.catalog().by_id(old_probe.id));
    ASSERT_TRUE(a.catalog().by_id(middle.id));
    EXPECT_FALSE(a.catalog().by_id(middle.id)->frames[0].raw_path);
    EXPECT_TRUE(a.catalog().by_id(fresh.id)->frames[0].raw_path);
    EXPECT_EQ(files_under(a.data_dir() / "raws").size(), 3U);
}

// Unrelated data filling the disk a little more before every pass: the floor deletes old days
// while that can restore it, but never the newest capture day, so the archive never empties.
TEST(Retention, FreeSpaceFloorNeverEmptiesTheArchive) {
    TempDir dir;
    auto disk = std::make_shared<SimulatedDisk>();
    auto o = options_for(dir, disk);
    o.min_free_bytes = 1'000'000;
    Archive a(o);
    const UtcTime t0 = utc("2026-12-10T10:00:00Z");
    for (int day = 0; day < 3; ++day)
        for (int i = 0; i < 2; ++i) a.store_probe(make_probe(t0 + std::chrono::days(day) + std::chrono::minutes(i)));
    const std::uint64_t archive_bytes = a.catalog().totals().total_bytes();
    for (int pass = 0; pass < 20; ++pass) {
        disk->capacity_bytes = disk->used_bytes(a.data_dir()) + o.min_free_bytes - archive_bytes / 8;
        a.enforce_retention(t0 + std::chrono::days(3));
    }
    EXPECT_EQ(a.catalog().totals().probes, 2);
    for (const auto& p : a.catalog().all_probes()) EXPECT_GE(p.capture_start, t0 + std::chrono::days(2));
}

// A forward clock jump of ten years with max_age_days: only what the archive's own days have
// aged out goes, not every probe the jumped clock calls old.
TEST(Retention, ForwardClockJumpDoesNotDeleteTheArchive) {
    TempDir dir;
    auto o = options_for(dir);
    o.max_age_days = 2;
    Archive a(o);
    const UtcTime t0 = utc("2026-12-10T10:00:00Z");
    for (int day = 0; day < 3; ++day) a.store_probe(make_probe(t0 + std::chrono::days(day)));
    const UtcTime jumped = t0 + std::chrono::days(3650);
    const RetentionReport r = a.enforce_retention(jumped);
    // Days 10, 11, 12 and a 2-day limit: the 2nd newest day (the 11th) stays, the 10th goes.
    EXPECT_EQ(r.probes_deleted, 1);
    EXPECT_EQ(a.catalog().totals().probes, 2);
    a.store_probe(make_probe(jumped));
    a.enforce_retention(jumped);
    EXPECT_EQ(a.catalog().totals().probes, 2);  // the jumped day and the newest real one
}

// A catalog that refuses the row (busy, I/O error) after the files are durable: the files stay,
// and the next start indexes them, so the probe is not lost.
TEST(Archive, CatalogErrorAfterDurableFilesKeepsThemForReindexing) {
    TempDir dir;
    std::string exr_relative;
    {
        Archive a(options_for(dir));
        a.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
        {
            sqlite3* db = nullptr;
            ASSERT_EQ(sqlite3_open((a.data_dir() / kCatalogFileName).c_str(), &db), SQLITE_OK);
            ASSERT_EQ(sqlite3_exec(db,
                                   "CREATE TRIGGER refuse BEFORE INSERT ON probes BEGIN "
                                   "SELECT RAISE(ABORT, 'injected catalog failure'); END;",
                                   nullptr, nullptr, nullptr),
                      SQLITE_OK);
            sqlite3_close(db);
        }
        try {
            a.store_probe(make_probe(utc("2026-12-13T10:16:00Z")));
            FAIL() << "the insert should have failed";
        } catch (const StorageFullError&) {
            FAIL() << "not a full disk";
        } catch (const StorageError& e) {
            EXPECT_NE(std::string(e.what()).find("kept"), std::string::npos) << e.what();
        }
        exr_relative = "probes/2026/12/13/20261213T101600Z.exr";
        EXPECT_TRUE(fs::exists(a.data_dir() / exr_relative));
        EXPECT_TRUE(fs::exists(a.data_dir() / "probes/2026/12/13/20261213T101600Z.jpg"));
        sqlite3* db = nullptr;
        ASSERT_EQ(sqlite3_open((a.data_dir() / kCatalogFileName).c_str(), &db), SQLITE_OK);
        ASSERT_EQ(sqlite3_exec(db, "DROP TRIGGER refuse", nullptr, nullptr, nullptr), SQLITE_OK);
        sqlite3_close(db);
    }
    Archive a(options_for(dir));
    EXPECT_EQ(a.recovery_report().reindexed, 1);
    EXPECT_TRUE(a.catalog().by_exr_path(exr_relative));
    EXPECT_EQ(a.catalog().totals().probes, 2);
}

// Reads never leave the data directory through a symlink, whether the file or a directory on
// the way is the link; links that stay inside still work.
TEST(Paths, OpenBeneathRefusesSymlinksThatLeaveTheRoot) {
    TempDir dir;
    const fs::path root = dir.path() / "data";
    const fs::path outside = dir.path() / "outside";
    fs::create_directories(root / "probes" / "2026");
    fs::create_directories(outside);
    std::ofstream(outside / "secret.txt") << "secret";
    std::ofstream(root / "probes" / "2026" / "inside.exr") << "probe";
    fs::create_symlink(outside / "secret.txt", root / "probes" / "2026" / "file-out.exr");
    fs::create_symlink(outside, root / "probes" / "2027");
    fs::create_symlink("inside.exr", root / "probes" / "2026" / "file-in.exr");
    for (const char* rel : {"probes/2026/file-out.exr", "probes/2027/secret.txt"}) {
        const int fd = open_beneath(root, rel);
        EXPECT_LT(fd, 0) << rel;
        if (fd >= 0) ::close(fd);
    }
    for (const char* rel : {"probes/2026/inside.exr", "probes/2026/file-in.exr"}) {
        const int fd = open_beneath(root, rel);
        EXPECT_GE(fd, 0) << rel << ": " << std::strerror(errno);
        if (fd >= 0) ::close(fd);
    }
}

TEST(Paths, RejectTricks) {
    EXPECT_TRUE(is_safe_relative_path("probes/2026/12/13/20261213T101500Z.exr"));
    for (const char* bad : {"", "/etc/passwd", "../catalog.sqlite3", "probes/../../x", "probes//x", "probes/./x",
                            "probes/x y", "probes/%2e%2e", "probes/x\\y"})
        EXPECT_FALSE(is_safe_relative_path(bad)) << bad;
    TempDir dir;
    Archive a(options_for(dir));
    EXPECT_THROW((void)a.absolute_path("../x"), std::invalid_argument);
    EXPECT_EQ(raw_relative_path_for("probes/2026/12/13/20261213T101500Z-1.exr", 4),
              "raws/2026/12/13/20261213T101500Z-1-f4.dng");
}

}  // namespace
}  // namespace skyprobe
