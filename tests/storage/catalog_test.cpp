#include "skyprobe/storage/catalog.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <fstream>
#include <set>

#include "storage/storage_test_util.hpp"

namespace skyprobe {
namespace {

using test::make_row;
using test::TempDir;
using test::utc;

void sql(const std::filesystem::path& db, const std::string& statement) {
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
    char* error = nullptr;
    const int rc = sqlite3_exec(h, statement.c_str(), nullptr, nullptr, &error);
    EXPECT_EQ(rc, SQLITE_OK) << (error ? error : "");
    sqlite3_free(error);
    sqlite3_close(h);
}

TEST(Catalog, CreatesTheCurrentSchemaWithWalAndForeignKeys) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    EXPECT_EQ(c.schema_version(), kCatalogSchemaVersion);
    EXPECT_EQ(c.quick_check(), "ok");
    // Foreign keys are on: deleting a probe removes its frames.
    const auto id = c.insert_probe(make_row(utc("2026-12-13T10:15:00Z"), "probes/a.exr", 4));
    EXPECT_EQ(c.totals().frames, 4);
    c.delete_probe(id);
    EXPECT_EQ(c.totals().frames, 0);
    EXPECT_TRUE(std::filesystem::exists(dir.path() / "catalog.sqlite3-wal"));
}

TEST(Catalog, MigratesFromVersionOneKeepingRows) {
    TempDir dir;
    const auto db = dir.path() / "catalog.sqlite3";
    create_catalog_at_version(db, 1);
    sql(db,
        "INSERT INTO probes (capture_start_ns, capture_end_ns, capture_start_utc, site_latitude_deg, "
        "site_longitude_deg, site_elevation_m, strategy, calibration_id, camera_backend, camera_model, simulated, "
        "flags, frame_count, exr_path, jpeg_path, exr_byte_size, jpeg_byte_size, exr_sha256, sun_azimuth_deg, "
        "sun_elevation_deg) VALUES (1000000000, 2000000000, '1970-01-01T00:00:01.000Z', 1, 2, 3, 'paper', 'cal', "
        "'sim', 'm', 1, '[\"x\"]', 0, 'probes/old.exr', 'probes/old.jpg', 10, 1, 'ff', 90, 10)");
    Catalog c(db);
    EXPECT_EQ(c.schema_version(), kCatalogSchemaVersion);
    const auto rows = c.all_probes();
    ASSERT_EQ(rows.size(), 1U);
    EXPECT_EQ(rows[0].exr_path, "probes/old.exr");
    EXPECT_EQ(rows[0].motion_dropped_samples, 0U);  // the column added by migration 2
    EXPECT_EQ(rows[0].flags, std::vector<std::string>{"x"});
    c.record_failure(utc("2026-12-13T10:00:00Z"), "camera timeout");  // table added by migration 2
    EXPECT_EQ(c.totals().failures, 1);
}

TEST(Catalog, RefusesANewerSchema) {
    TempDir dir;
    const auto db = dir.path() / "catalog.sqlite3";
    { Catalog c(db); }
    sql(db, "PRAGMA user_version = 99");
    try {
        Catalog c(db);
        FAIL();
    } catch (const StorageError& e) {
        EXPECT_NE(std::string(e.what()).find("newer"), std::string::npos) << e.what();
    }
}

TEST(Catalog, ANonDatabaseFileIsCorrupt) {
    TempDir dir;
    const auto db = dir.path() / "catalog.sqlite3";
    std::ofstream(db) << std::string(8192, 'x');
    EXPECT_THROW(Catalog c(db), CatalogCorruptError);
}

TEST(Catalog, RoundTripsAProbeWithFrames) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    ProbeRow row = make_row(utc("2026-12-13T10:15:00Z"), "probes/2026/12/13/20261213T101500Z.exr", 5);
    row.frames[2].raw_path = "raws/2026/12/13/20261213T101500Z-f2.dng";
    row.frames[2].raw_byte_size = 12345;
    const auto id = c.insert_probe(row);
    const auto back = c.by_id(id);
    ASSERT_TRUE(back);
    EXPECT_EQ(back->capture_start, row.capture_start);
    EXPECT_EQ(back->capture_end, row.capture_end);
    EXPECT_EQ(back->exr_path, row.exr_path);
    EXPECT_EQ(back->flags, row.flags);
    EXPECT_EQ(back->motion_dropped_samples, 7U);
    EXPECT_TRUE(back->simulated);
    ASSERT_EQ(back->frames.size(), 5U);
    EXPECT_EQ(back->frames[2].raw_path, row.frames[2].raw_path);
    EXPECT_FALSE(back->frames[1].raw_path);
    EXPECT_DOUBLE_EQ(back->frames[3].settings.shutter_s, row.frames[3].settings.shutter_s);
    EXPECT_EQ(back->frames[4].exposure_start, row.frames[4].exposure_start);
    EXPECT_EQ(c.totals().raw_bytes, 12345U);
    EXPECT_FALSE(c.by_id(id + 100));
    // The EXR path is unique.
    EXPECT_THROW(c.insert_probe(row), StorageError);
    EXPECT_EQ(c.totals().probes, 1);
}

TEST(Catalog, LatestSkipsMissingProbes) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    EXPECT_FALSE(c.latest());
    const auto a = c.insert_probe(make_row(utc("2026-12-13T10:00:00Z"), "probes/a.exr"));
    const auto b = c.insert_probe(make_row(utc("2026-12-13T10:01:00Z"), "probes/b.exr"));
    EXPECT_EQ(c.latest()->id, b);
    c.set_status(b, ProbeStatus::missing);
    EXPECT_EQ(c.latest()->id, a);
    EXPECT_EQ(c.by_id(b)->status, ProbeStatus::missing);
}

TEST(Catalog, PagesWithAnOpaqueCursorIncludingTies) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    const UtcTime t0 = utc("2026-12-13T00:00:00Z");
    std::vector<std::int64_t> ids;
    for (int i = 0; i < 25; ++i) {
        // Pairs share a capture start, so the id must break ties.
        const UtcTime t = t0 + std::chrono::minutes(i / 2);
        ids.push_back(c.insert_probe(make_row(t, "probes/p" + std::to_string(i) + ".exr")));
    }
    ProbeQuery q;
    q.limit = 10;
    std::vector<std::int64_t> seen;
    int pages = 0;
    for (;;) {
        const ProbePage page = c.list(q);
        ++pages;
        for (const auto& p : page.probes) seen.push_back(p.id);
        if (!page.next_cursor) break;
        q.cursor = page.next_cursor;
    }
    EXPECT_EQ(pages, 3);
    EXPECT_EQ(seen, ids);

    // A window is half-open on capture_start.
    ProbeQuery w;
    w.from = t0 + std::chrono::minutes(2);
    w.to = t0 + std::chrono::minutes(4);
    const auto window = c.list(w);
    ASSERT_EQ(window.probes.size(), 4U);
    EXPECT_EQ(window.probes.front().id, ids[4]);
    EXPECT_EQ(window.probes.back().id, ids[7]);
    EXPECT_FALSE(window.next_cursor);
    EXPECT_EQ(c.count(w.from, w.to), 4);
    EXPECT_EQ(c.count(std::nullopt, std::nullopt), 25);
}

TEST(Catalog, RejectsBadCursorsAndLimits) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    for (const char* bad : {"", "zz", "abc", "6331", "633a313a32", "'; DROP TABLE probes; --"}) {
        ProbeQuery q;
        q.cursor = bad;
        EXPECT_THROW((void)c.list(q), CursorError) << bad;
    }
    ProbeQuery zero;
    zero.limit = 0;
    EXPECT_THROW((void)c.list(zero), std::invalid_argument);
    ProbeQuery huge;
    huge.limit = kMaxPageLimit + 1;
    EXPECT_THROW((void)c.list(huge), std::invalid_argument);
}

TEST(Catalog, CountsPerUtcDayAndTotals) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    c.insert_probe(make_row(utc("2026-12-12T23:59:59Z"), "probes/a.exr"));
    c.insert_probe(make_row(utc("2026-12-13T00:00:00Z"), "probes/b.exr"));
    c.insert_probe(make_row(utc("2026-12-13T12:00:00Z"), "probes/c.exr"));
    const auto days = c.counts_per_utc_day(std::nullopt, std::nullopt);
    ASSERT_EQ(days.size(), 2U);
    EXPECT_EQ(days[0].utc_date, "2026-12-12");
    EXPECT_EQ(days[0].probes, 1);
    EXPECT_EQ(days[1].utc_date, "2026-12-13");
    EXPECT_EQ(days[1].probes, 2);
    const auto totals = c.totals();
    EXPECT_EQ(totals.probes, 3);
    EXPECT_EQ(totals.frames, 9);
    EXPECT_EQ(totals.exr_bytes, 3000U);
    EXPECT_EQ(totals.total_bytes(), 3300U);
    EXPECT_EQ(c.total_bytes(), 3300U);
}

TEST(Catalog, RecordsFailures) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    c.record_failure(utc("2026-12-13T10:00:00Z"), "camera disconnected");
    c.record_failure(utc("2026-12-13T11:00:00Z"), "timeout");
    const auto all = c.failures(std::nullopt, std::nullopt, 10);
    ASSERT_EQ(all.size(), 2U);
    EXPECT_EQ(all[0].reason, "timeout");  // newest first
    EXPECT_EQ(c.failures(utc("2026-12-13T10:30:00Z"), std::nullopt, 10).size(), 1U);
}

TEST(Catalog, OldestRawsInCaptureOrder) {
    TempDir dir;
    Catalog c(dir.path() / "catalog.sqlite3");
    auto newer = make_row(utc("2026-12-13T11:00:00Z"), "probes/new.exr", 2);
    auto older = make_row(utc("2026-12-13T10:00:00Z"), "probes/old.exr", 2);
    for (auto* r : {&newer, &older})
        for (auto& f : r->frames) f.raw_path = r->exr_path + "-f" + std::to_string(f.index) + ".dng";
    c.insert_probe(newer);
    const auto old_id = c.insert_probe(older);
    const auto raws = c.oldest_raws(3);
    ASSERT_EQ(raws.size(), 3U);
    EXPECT_EQ(raws[0].probe_id, old_id);
    EXPECT_EQ(raws[1].probe_id, old_id);
    EXPECT_NE(raws[2].probe_id, old_id);
    c.clear_raw(old_id, 0);
    EXPECT_EQ(c.all_raw_paths().size(), 3U);
}

}  // namespace
}  // namespace skyprobe
