// Products for probes archived without them: the catalog's migration from schema 2 (a real SQLite
// file), and the start-up backfill over a real archive: products from the EXR header, computed
// from the pixels, or recorded as an error with its cause and tried again at the next start.
#include <sqlite3.h>

#include <httplib.h>

#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

void sql(const fs::path& db, const std::string& statement) {
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
    char* error = nullptr;
    const int rc = sqlite3_exec(h, statement.c_str(), nullptr, nullptr, &error);
    const std::string message = error ? error : "";
    sqlite3_free(error);
    sqlite3_close(h);
    ASSERT_EQ(rc, SQLITE_OK) << message;
}

SkyProducts example_products() {
    SkyProducts p;
    p.illuminance.ghi_lx = MeasuredValue::of(81234.5);
    p.illuminance.dhi_lx = MeasuredValue::of(12000.25, true);
    p.illuminance.dni_lx = MeasuredValue::of(90000.0);
    p.illuminance.dni_from_difference_lx = MeasuredValue::of(89500.0);
    p.illuminance.dni_disagreement_fraction = MeasuredValue::of(-0.0055);
    p.illuminance.vertical_lx = {MeasuredValue::of(9000.0), MeasuredValue::of(30000.0),
                                 MeasuredValue::of(52000.0, true), MeasuredValue::of(11000.0)};
    p.sun.azimuth_deg = MeasuredValue::of(181.5);
    p.sun.elevation_deg = MeasuredValue::of(60.25);
    p.sun.illuminance_lx = MeasuredValue::of(91000.0);
    p.sun.solid_angle_sr = MeasuredValue::of(6.8e-5);
    p.sun.rgb = MeasuredRgb::of(Rgb{95000.0, 91000.0, 80000.0});
    p.sun.ephemeris_offset_deg = MeasuredValue::of(0.02);
    p.sun.visible = MeasuredFlag::of(true);
    p.sun.direct_share = MeasuredValue::of(0.97);
    p.sun.ephemeris_azimuth_deg = 181.4;
    p.sun.ephemeris_elevation_deg = 60.2;
    p.clouds.fraction = MeasuredValue::not_available("no daylight colour to read");
    return p;
}

TEST(ProductsCatalog, MigratesASchema2CatalogAndKeepsItsProbes) {
    TempDir dir("migrate");
    const fs::path db = dir.path / "catalog.sqlite3";
    create_catalog_at_version(db, 2);
    sql(db,
        "INSERT INTO probes (capture_start_ns, capture_end_ns, capture_start_utc, site_latitude_deg, "
        "site_longitude_deg, site_elevation_m, strategy, calibration_id, camera_backend, camera_model, simulated, "
        "frame_count, exr_path, jpeg_path, exr_byte_size, jpeg_byte_size, exr_sha256, sun_azimuth_deg, "
        "sun_elevation_deg) VALUES (1782036000000000000, 1782036060000000000, '2026-06-21T10:00:00Z', 47.4, 8.5, "
        "408, 'paper', 'cal', 'sim', 'SIM', 1, 3, 'probes/a.exr', 'probes/a.jpg', 10, 5, 'ab', 180, 60)");
    Catalog catalog(db);
    EXPECT_EQ(catalog.schema_version(), 3);
    ASSERT_EQ(catalog.totals().probes, 1);
    const auto work_list = catalog.probes_without_products(10);
    ASSERT_EQ(work_list.size(), 1u);
    EXPECT_EQ(work_list[0].exr_path, "probes/a.exr");
    EXPECT_FALSE(catalog.products_of(work_list[0].id));

    const SkyProducts p = example_products();
    const UtcTime computed = parse_iso8601("2026-06-22T00:00:00Z");
    catalog.put_products(work_list[0].id, p, 60.21, computed);
    const auto record = catalog.products_of(work_list[0].id);
    ASSERT_TRUE(record && record->products);
    EXPECT_EQ(*record->products, p);
    EXPECT_EQ(record->computed_at, computed);
    EXPECT_DOUBLE_EQ(record->sun_apparent_elevation_deg, 60.21);
    EXPECT_TRUE(catalog.probes_without_products(10).empty());

    // The series reads each figure from its own column: the same products, limits included.
    const auto series =
        catalog.products_series(parse_iso8601("2026-06-21T00:00:00Z"), parse_iso8601("2026-06-22T00:00:00Z"));
    ASSERT_EQ(series.size(), 1u);
    EXPECT_EQ(series[0].products, p);
    EXPECT_EQ(series[0].probe_id, work_list[0].id);
    EXPECT_DOUBLE_EQ(series[0].sun_apparent_elevation_deg, 60.21);
    // Outside the window: nothing.
    EXPECT_TRUE(
        catalog.products_series(parse_iso8601("2026-06-22T00:00:00Z"), parse_iso8601("2026-06-23T00:00:00Z")).empty());
}

TEST(ProductsCatalog, AnErrorIsRecordedRetriedAndReplacedAndProductsGoWithTheirProbe) {
    TempDir dir("errors");
    Catalog catalog(dir.path / "catalog.sqlite3");
    ProbeRow row;
    row.capture_start = parse_iso8601("2026-06-21T10:00:00Z");
    row.capture_end = row.capture_start + 60s;
    row.exr_path = "probes/b.exr";
    const std::int64_t id = catalog.insert_probe(row);
    const UtcTime now = parse_iso8601("2026-06-21T10:02:00Z");
    catalog.put_products_error(id, "reading the probe file failed: truncated", now);
    auto record = catalog.products_of(id);
    ASSERT_TRUE(record);
    EXPECT_FALSE(record->products);
    EXPECT_EQ(record->error, "reading the probe file failed: truncated");
    EXPECT_EQ(catalog.probes_without_products(10).size(), 1u);  // tried again
    EXPECT_TRUE(catalog.products_series(row.capture_start, row.capture_end).empty());
    const auto buckets = catalog.counts_per_bucket(std::chrono::minutes(15));
    ASSERT_EQ(buckets.size(), 1u);
    EXPECT_EQ(buckets[0].start, row.capture_start);
    EXPECT_EQ(buckets[0].probes, 1);
    EXPECT_EQ(buckets[0].with_products, 0);

    catalog.put_products(id, example_products(), 60.0, now);
    record = catalog.products_of(id);
    ASSERT_TRUE(record && record->products);
    EXPECT_TRUE(record->error.empty());
    EXPECT_EQ(catalog.counts_per_bucket(std::chrono::minutes(15))[0].with_products, 1);

    EXPECT_THROW(catalog.put_products(id + 100, example_products(), 60.0, now), StorageError);
    catalog.delete_probe(id);
    EXPECT_FALSE(catalog.products_of(id));
}

// A clear midday's probes archived by the daemon, then made old: their products rows deleted, one
// file rewritten without the header attribute, one broken.
class Backfill : public ::testing::Test {
protected:
    void SetUp() override {
        config_ = simulator_config(dir_.path / "data");
        config_.camera.simulator.scene = "clear";
        config_.clock.start = parse_iso8601("2026-06-21T10:00:00Z");
        {
            ServiceOptions options;
            options.config = config_;
            Service service(std::move(options));
            service.start();
            ASSERT_TRUE(wait_for(
                [&] {
                    const auto rows = service.catalog().all_probes();
                    if (rows.size() < 3) return false;
                    for (const auto& r : rows)
                        if (!service.catalog().products_of(r.id)) return false;
                    return true;
                },
                90s, 50ms));
            service.stop();
            for (const auto& r : service.catalog().all_probes()) {
                const auto record = service.catalog().products_of(r.id);
                ASSERT_TRUE(record && record->products) << r.id << (record ? record->error : "");
                rows_.push_back(r);
                original_.push_back(*record->products);
            }
        }
        sql(dir_.path / "data" / kCatalogFileName, "DELETE FROM products");
        // Night over Zurich: the backfill runs while the loop sleeps, and no new probe arrives.
        config_.clock.start = parse_iso8601("2026-06-21T23:00:00Z");
    }
    fs::path exr(std::size_t k) const { return dir_.path / "data" / rows_[k].exr_path; }
    std::unique_ptr<Service> start_service() {
        ServiceOptions options;
        options.config = config_;
        auto service = std::make_unique<Service>(std::move(options));
        service->start();
        return service;
    }

    TempDir dir_{"backfill"};
    DaemonConfig config_;
    std::vector<ProbeRow> rows_;
    std::vector<SkyProducts> original_;
};

TEST_F(Backfill, OldProbesGetTheirProductsFromTheHeaderOrThePixelsAndAFailureSaysWhy) {
    ASSERT_GE(rows_.size(), 3u);
    {
        Probe probe = read_probe_exr(exr(0));
        probe.metadata.products_json.clear();
        write_probe_exr(probe, exr(0));
        ASSERT_TRUE(read_probe_metadata(exr(0)).products_json.empty());
    }
    const std::string broken_bytes = read_text(exr(2));
    write_text(exr(2), "not an EXR any more");

    auto service = start_service();
    Catalog& catalog = service->catalog();
    ASSERT_TRUE(wait_for(
        [&] {
            for (const auto& r : rows_)
                if (!catalog.products_of(r.id)) return false;
            return true;
        },
        60s, 50ms));
    // Computed again from the pixels with the same calibration: the same products.
    EXPECT_EQ(*catalog.products_of(rows_[0].id)->products, original_[0]);
    EXPECT_EQ(*catalog.products_of(rows_[1].id)->products, original_[1]);  // from the header
    const auto failed = catalog.products_of(rows_[2].id);
    EXPECT_FALSE(failed->products);
    EXPECT_NE(failed->error.find("reading the probe file failed"), std::string::npos) << failed->error;

    httplib::Client client("127.0.0.1", service->http_port());
    auto r = client.Get("/api/v1/probes/" + std::to_string(rows_[2].id) + "/products");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 404);
    EXPECT_EQ(json::parse(r->body)["error"]["code"], "products_failed");
    EXPECT_NE(json::parse(r->body)["error"]["message"].get<std::string>().find("reading the probe file failed"),
              std::string::npos);
    r = client.Get("/api/v1/probes/" + std::to_string(rows_[2].id));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_NE(json::parse(r->body)["products"]["error"].get<std::string>().find("reading"), std::string::npos);
    service.reset();

    // The file is back: the next start-up gives the probe its products.
    write_text(exr(2), broken_bytes);
    service = start_service();
    ASSERT_TRUE(wait_for(
        [&] {
            const auto record = service->catalog().products_of(rows_[2].id);
            return record && record->products;
        },
        60s, 50ms));
    EXPECT_EQ(*service->catalog().products_of(rows_[2].id)->products, original_[2]);
}

TEST_F(Backfill, IsOffWhenTheConfigSaysSo) {
    config_.products.backfill_at_start = false;
    auto service = start_service();
    std::this_thread::sleep_for(1s);  // time a backfill would have needed for three small probes
    for (const auto& r : rows_) EXPECT_FALSE(service->catalog().products_of(r.id)) << r.id;
}

}  // namespace
}  // namespace skyprobe::daemon
