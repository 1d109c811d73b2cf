// The SQLite catalog of the archive: a row per probe, a row per frame, a row per failed attempt.
// One connection guarded by a mutex: the capture loop writes, HTTP threads read; every query is
// short, and WAL keeps readers of other processes (sqlite3 CLI) from blocking the writer.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "skyprobe/capture/camera.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/sky_products.hpp"

struct sqlite3;

namespace skyprobe {

class StorageError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};
// The disk (or the file-size limit) is full: the caller degrades instead of failing.
class StorageFullError : public StorageError {
public:
    using StorageError::StorageError;
};
// The database file is not a healthy SQLite catalog.
class CatalogCorruptError : public StorageError {
public:
    using StorageError::StorageError;
};
// A malformed or foreign pagination cursor (the client's fault: HTTP 400).
class CursorError : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

enum class ProbeStatus { ok, missing };
const char* to_string(ProbeStatus s);  // "ok", "missing"

// A frame as the catalog holds it: the probe's frame record, its place and its kept raw file.
struct FrameRow : FrameRecord {
    int index = 0;  // 0-based, in capture order
    std::optional<std::string> raw_path;  // relative to the data directory, when kept
    std::uint64_t raw_byte_size = 0;
};

struct ProbeRow {
    std::int64_t id = 0;  // assigned by insert_probe
    UtcTime capture_start{};
    UtcTime capture_end{};
    Site site;
    std::string strategy;
    std::string calibration_id;
    std::string camera_backend;
    std::string camera_model;
    bool simulated = false;
    std::vector<std::string> flags;  // stored as a JSON array of strings
    int frame_count = 0;
    std::string exr_path;   // relative to the data directory
    std::string jpeg_path;  // relative to the data directory; empty when there is no preview
    std::uint64_t exr_byte_size = 0;
    std::uint64_t jpeg_byte_size = 0;
    std::string exr_sha256;  // lowercase hex SHA-256 of the EXR file (also a strong ETag)
    double sun_azimuth_deg = 0.0;
    double sun_elevation_deg = 0.0;
    std::uint64_t motion_dropped_samples = 0;
    ProbeStatus status = ProbeStatus::ok;
    std::vector<FrameRow> frames;  // filled by by_id(); list queries leave it empty
};

struct FailureRow {
    std::int64_t id = 0;
    UtcTime time{};
    std::string reason;
};

// Half-open time window [from, to) on capture_start; either end may be open.
struct ProbeQuery {
    std::optional<UtcTime> from;
    std::optional<UtcTime> to;
    int limit = 100;                    // 1..kMaxPageLimit
    std::optional<std::string> cursor;  // next_cursor of the previous page
    bool include_missing = true;        // rows whose files are gone
};
inline constexpr int kMaxPageLimit = 1000;

struct ProbePage {
    std::vector<ProbeRow> probes;            // ascending by (capture_start, id)
    std::optional<std::string> next_cursor;  // empty on the last page
};

struct DayCount {
    std::string utc_date;  // YYYY-MM-DD
    std::int64_t probes = 0;
};

struct CatalogTotals {
    std::int64_t probes = 0;
    std::int64_t missing_probes = 0;
    std::int64_t frames = 0;
    std::int64_t failures = 0;
    std::uint64_t exr_bytes = 0;
    std::uint64_t jpeg_bytes = 0;
    std::uint64_t raw_bytes = 0;
    std::uint64_t total_bytes() const { return exr_bytes + jpeg_bytes + raw_bytes; }
};

// A probe's sky products as the catalog keeps them (table products, schema version 3): the products,
// or why they could not be computed for it.
struct ProductsRecord {
    std::int64_t probe_id = 0;
    std::optional<SkyProducts> products;  // empty when computing them failed
    std::string error;                    // set exactly when products is empty
    // The sun's apparent (refracted) elevation at the probe's sun reference time: the air mass its
    // light crossed (kasten_young_air_mass of 90° minus it).
    double sun_apparent_elevation_deg = 0.0;
    UtcTime computed_at{};
};

// One probe of a day's series: the catalog's figures of its products (every figure of SkyProducts
// has a column, so the products are whole), read without opening the EXR or parsing JSON.
struct ProductsSeriesRow {
    std::int64_t probe_id = 0;
    UtcTime capture_start{};
    std::vector<std::string> flags;  // the probe's
    int frame_count = 0;              // the probe's
    double sun_apparent_elevation_deg = 0.0;
    SkyProducts products;
};

// Probes and probes with products whose capture_start falls in [start, start + bucket).
struct BucketCount {
    UtcTime start{};
    std::int64_t probes = 0;
    std::int64_t with_products = 0;
};

// The schema version this build writes (PRAGMA user_version).
inline constexpr int kCatalogSchemaVersion = 3;

class Catalog {
public:
    // Opens (creating if needed) and migrates to kCatalogSchemaVersion. Throws CatalogCorruptError
    // when the file is not a database, StorageError otherwise (both name the file).
    explicit Catalog(const std::filesystem::path& db_path);
    ~Catalog();
    Catalog(const Catalog&) = delete;
    Catalog& operator=(const Catalog&) = delete;

    const std::filesystem::path& path() const { return path_; }
    int schema_version() const;
    // PRAGMA quick_check: "ok" or the first problems SQLite reports.
    std::string quick_check() const;

    // Inserts the probe and its frames in one transaction; returns the new id. A probe with the
    // same exr_path already present is a StorageError (the path is unique).
    std::int64_t insert_probe(const ProbeRow& row);
    void record_failure(UtcTime time, const std::string& reason);

    std::optional<ProbeRow> latest() const;                // newest "ok" probe by capture_start
    std::optional<ProbeRow> by_id(std::int64_t id) const;  // with frames
    std::optional<ProbeRow> by_exr_path(const std::string& relative_path) const;
    ProbePage list(const ProbeQuery& query) const;  // throws CursorError, std::invalid_argument (limit)
    std::int64_t count(std::optional<UtcTime> from, std::optional<UtcTime> to) const;
    std::vector<DayCount> counts_per_utc_day(std::optional<UtcTime> from, std::optional<UtcTime> to) const;
    std::vector<FailureRow> failures(std::optional<UtcTime> from, std::optional<UtcTime> to, int limit) const;
    CatalogTotals totals() const;
    std::uint64_t total_bytes() const { return totals().total_bytes(); }

    // Products (one row per probe; a probe's row goes with it). put_products replaces an earlier
    // record of the probe, so a failed computation can be retried. A probe id with no probe row is
    // a StorageError.
    void put_products(std::int64_t probe_id, const SkyProducts& products, double sun_apparent_elevation_deg,
                      UtcTime computed_at);
    void put_products_error(std::int64_t probe_id, const std::string& error, UtcTime computed_at);
    std::optional<ProductsRecord> products_of(std::int64_t probe_id) const;
    // Probes with status ok whose products are not recorded, or whose computation failed, oldest
    // first: the backfill's work list.
    std::vector<ProbeRow> probes_without_products(int limit) const;
    // The probes with products in [from, to) on capture_start, ascending by (capture_start, id).
    std::vector<ProductsSeriesRow> products_series(UtcTime from, UtcTime to) const;
    // Counts per bucket of `bucket` (a divisor of an hour: whole quarter hours keep every time zone's
    // local days apart), ascending; buckets without probes are left out.
    std::vector<BucketCount> counts_per_bucket(Duration bucket) const;

    // Maintenance used by the archive (reconcile, retention).
    std::vector<ProbeRow> all_probes() const;  // without frames, ascending
    void set_status(std::int64_t id, ProbeStatus status);
    // The EXR's size and checksum after its file was replaced (rewrite_probe_exr).
    void set_exr_file(std::int64_t id, std::uint64_t exr_byte_size, const std::string& exr_sha256);
    void delete_probe(std::int64_t id);  // frames go with it (ON DELETE CASCADE)
    // Oldest probes first (capture_start, id).
    std::vector<ProbeRow> oldest_probes(int limit) const;
    // The start (00:00 UTC) of the n-th newest UTC day with a probe (n >= 1), if there are n such days.
    std::optional<UtcTime> nth_newest_capture_day(int n) const;
    struct RawRef {
        std::int64_t probe_id;
        int frame_index;
        std::string raw_path;
        std::uint64_t raw_byte_size;
        UtcTime capture_start;
    };
    std::vector<RawRef> oldest_raws(int limit) const;
    void clear_raw(std::int64_t probe_id, int frame_index);
    std::vector<std::string> all_raw_paths() const;

private:
    void exec(const char* sql) const;
    void migrate();
    std::filesystem::path path_;
    sqlite3* db_ = nullptr;
    mutable std::mutex mutex_;
};

// Creates a catalog at an older schema version (for migration tests and tooling).
void create_catalog_at_version(const std::filesystem::path& db_path, int version);

}  // namespace skyprobe
