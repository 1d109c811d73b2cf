#include "skyprobe/storage/catalog.hpp"

#include <sqlite3.h>

#include <charconv>
#include <cstdio>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "sqlite_statement.hpp"

namespace skyprobe {

namespace {

using namespace catalog_sql;

// Migrations, applied in order, each in its own transaction together with the new user_version.
// Never edit a released step: add a new one.
struct Migration {
    int version;
    const char* sql;
};

constexpr Migration kMigrations[] = {
    {1, R"sql(
CREATE TABLE probes (
    id INTEGER PRIMARY KEY,
    capture_start_ns INTEGER NOT NULL,      -- UTC, nanoseconds since the Unix epoch
    capture_end_ns INTEGER NOT NULL,
    capture_start_utc TEXT NOT NULL,        -- the same instant, ISO-8601, for people using sqlite3
    site_latitude_deg REAL NOT NULL,
    site_longitude_deg REAL NOT NULL,
    site_elevation_m REAL NOT NULL,
    strategy TEXT NOT NULL,
    calibration_id TEXT NOT NULL,
    camera_backend TEXT NOT NULL,
    camera_model TEXT NOT NULL,
    simulated INTEGER NOT NULL CHECK (simulated IN (0, 1)),
    flags TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(flags)),
    frame_count INTEGER NOT NULL CHECK (frame_count >= 0),
    exr_path TEXT NOT NULL UNIQUE,
    jpeg_path TEXT NOT NULL,
    exr_byte_size INTEGER NOT NULL,
    jpeg_byte_size INTEGER NOT NULL,
    exr_sha256 TEXT NOT NULL,
    sun_azimuth_deg REAL NOT NULL,
    sun_elevation_deg REAL NOT NULL,
    status TEXT NOT NULL DEFAULT 'ok' CHECK (status IN ('ok', 'missing'))
);
CREATE INDEX probes_by_start ON probes (capture_start_ns, id);
CREATE TABLE frames (
    probe_id INTEGER NOT NULL REFERENCES probes (id) ON DELETE CASCADE,
    frame_index INTEGER NOT NULL,
    f_number REAL NOT NULL,
    shutter_s REAL NOT NULL,
    iso INTEGER NOT NULL,
    exposure_start_ns INTEGER NOT NULL,
    exposure_end_ns INTEGER NOT NULL,
    saturated_sky_fraction REAL NOT NULL,
    underexposed_sky_fraction REAL NOT NULL,
    reason TEXT NOT NULL,
    raw_path TEXT,
    raw_byte_size INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (probe_id, frame_index)
);
)sql"},
    {2, R"sql(
ALTER TABLE probes ADD COLUMN motion_dropped_samples INTEGER NOT NULL DEFAULT 0;
CREATE TABLE failures (
    id INTEGER PRIMARY KEY,
    time_ns INTEGER NOT NULL,
    time_utc TEXT NOT NULL,
    reason TEXT NOT NULL
);
CREATE INDEX failures_by_time ON failures (time_ns);
CREATE INDEX frames_with_raws ON frames (raw_path) WHERE raw_path IS NOT NULL;
)sql"},
    // The sky products of each probe. Column names are the products' JSON paths, so the catalog, the
    // JSON and the CSV name each figure alike. A NULL figure is not available (its reason in
    // not_available, a JSON object by figure name); lower_bounds lists the figures that are lower
    // bounds. products_json is the whole record in the products' one JSON form; error is set instead
    // when they could not be computed.
    {3, R"sql(
CREATE TABLE products (
    probe_id INTEGER PRIMARY KEY REFERENCES probes (id) ON DELETE CASCADE,
    computed_at_ns INTEGER NOT NULL,
    products_json TEXT CHECK (products_json IS NULL OR json_valid(products_json)),
    error TEXT,
    sun_apparent_elevation_deg REAL NOT NULL DEFAULT 0,
    "illuminance.ghi_lx" REAL,
    "illuminance.dhi_lx" REAL,
    "illuminance.dni_lx" REAL,
    "illuminance.dni_from_difference_lx" REAL,
    "illuminance.dni_disagreement_fraction" REAL,
    "illuminance.vertical_lx.N" REAL,
    "illuminance.vertical_lx.E" REAL,
    "illuminance.vertical_lx.S" REAL,
    "illuminance.vertical_lx.W" REAL,
    "sun.azimuth_deg" REAL,
    "sun.elevation_deg" REAL,
    "sun.illuminance_lx" REAL,
    "sun.solid_angle_sr" REAL,
    "sun.rgb.r" REAL,
    "sun.rgb.g" REAL,
    "sun.rgb.b" REAL,
    "sun.ephemeris_offset_deg" REAL,
    "sun.visible" INTEGER CHECK ("sun.visible" IS NULL OR "sun.visible" IN (0, 1)),
    "sun.direct_share" REAL,
    "sun.ephemeris_azimuth_deg" REAL,
    "sun.ephemeris_elevation_deg" REAL,
    "clouds.fraction" REAL,
    lower_bounds TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(lower_bounds)),
    not_available TEXT NOT NULL DEFAULT '{}' CHECK (json_valid(not_available)),
    CHECK ((products_json IS NULL) <> (error IS NULL))
);
)sql"},
};

constexpr const char* kProbeColumns =
    "id, capture_start_ns, capture_end_ns, site_latitude_deg, site_longitude_deg, site_elevation_m, strategy, "
    "calibration_id, camera_backend, camera_model, simulated, flags, frame_count, exr_path, jpeg_path, "
    "exr_byte_size, jpeg_byte_size, exr_sha256, sun_azimuth_deg, sun_elevation_deg, motion_dropped_samples, status";

ProbeRow read_probe(const Statement& s) {
    ProbeRow r;
    r.id = s.int64(0);
    r.capture_start = from_ns(s.int64(1));
    r.capture_end = from_ns(s.int64(2));
    r.site = {s.real(3), s.real(4), s.real(5)};
    r.strategy = s.text(6);
    r.calibration_id = s.text(7);
    r.camera_backend = s.text(8);
    r.camera_model = s.text(9);
    r.simulated = s.int64(10) != 0;
    const auto flags = nlohmann::json::parse(s.text(11), nullptr, false);
    if (flags.is_array())
        for (const auto& f : flags)
            if (f.is_string()) r.flags.push_back(f.get<std::string>());
    r.frame_count = static_cast<int>(s.int64(12));
    r.exr_path = s.text(13);
    r.jpeg_path = s.text(14);
    r.exr_byte_size = static_cast<std::uint64_t>(s.int64(15));
    r.jpeg_byte_size = static_cast<std::uint64_t>(s.int64(16));
    r.exr_sha256 = s.text(17);
    r.sun_azimuth_deg = s.real(18);
    r.sun_elevation_deg = s.real(19);
    r.motion_dropped_samples = static_cast<std::uint64_t>(s.int64(20));
    r.status = s.text(21) == "missing" ? ProbeStatus::missing : ProbeStatus::ok;
    return r;
}

std::string select_probes(const std::string& tail) {
    return std::string("SELECT ") + kProbeColumns + " FROM probes " + tail;
}

// The cursor is the (capture_start_ns, id) of the last row of a page, hex-encoded so clients
// treat it as opaque.
std::string encode_cursor(std::int64_t start_ns, std::int64_t id) {
    const std::string plain = "c1:" + std::to_string(start_ns) + ":" + std::to_string(id);
    static constexpr char kHex[] = "0123456789abcdef";
    std::string out;
    for (unsigned char ch : plain) {
        out += kHex[ch >> 4];
        out += kHex[ch & 15];
    }
    return out;
}

std::pair<std::int64_t, std::int64_t> decode_cursor(const std::string& cursor) {
    auto bad = [&] {
        return CursorError("invalid cursor \"" + cursor.substr(0, 64) + "\": pass next_cursor from a previous page");
    };
    if (cursor.empty() || cursor.size() % 2 != 0 || cursor.size() > 128) throw bad();
    std::string plain;
    for (std::size_t i = 0; i < cursor.size(); i += 2) {
        unsigned value = 0;
        const auto [p, ec] = std::from_chars(cursor.data() + i, cursor.data() + i + 2, value, 16);
        if (ec != std::errc() || p != cursor.data() + i + 2) throw bad();
        plain += static_cast<char>(value);
    }
    if (plain.rfind("c1:", 0) != 0) throw bad();
    const auto colon = plain.find(':', 3);
    if (colon == std::string::npos) throw bad();
    std::int64_t start = 0, id = 0;
    const std::string a = plain.substr(3, colon - 3), b = plain.substr(colon + 1);
    const auto ra = std::from_chars(a.data(), a.data() + a.size(), start);
    const auto rb = std::from_chars(b.data(), b.data() + b.size(), id);
    if (a.empty() || b.empty() || ra.ec != std::errc() || rb.ec != std::errc() || ra.ptr != a.data() + a.size() ||
        rb.ptr != b.data() + b.size())
        throw bad();
    return {start, id};
}

void load_frames(sqlite3* db, const std::filesystem::path& path, ProbeRow& row) {
    Statement s(db,
                "SELECT frame_index, f_number, shutter_s, iso, exposure_start_ns, exposure_end_ns, "
                "saturated_sky_fraction, underexposed_sky_fraction, reason, raw_path, raw_byte_size "
                "FROM frames WHERE probe_id = ? ORDER BY frame_index",
                path);
    s.bind(1, row.id);
    while (s.step()) {
        FrameRow f;
        f.index = static_cast<int>(s.int64(0));
        f.settings = {s.real(1), s.real(2), static_cast<int>(s.int64(3))};
        f.exposure_start = from_ns(s.int64(4));
        f.exposure_end = from_ns(s.int64(5));
        f.saturated_sky_fraction = s.real(6);
        f.underexposed_sky_fraction = s.real(7);
        f.reason = s.text(8);
        if (!s.is_null(9)) f.raw_path = s.text(9);
        f.raw_byte_size = static_cast<std::uint64_t>(s.int64(10));
        row.frames.push_back(std::move(f));
    }
}

// The first probe row `s` yields, with its frames (the lookups by key and the newest probe).
std::optional<ProbeRow> first_probe_with_frames(Statement& s, sqlite3* db, const std::filesystem::path& path) {
    if (!s.step()) return std::nullopt;
    ProbeRow r = read_probe(s);
    load_frames(db, path, r);
    return r;
}

// Binds the optional [from, to) window as parameters 1 and 2 (NULL = open end).
void bind_window(Statement& s, std::optional<UtcTime> from, std::optional<UtcTime> to) {
    s.bind_optional(1, from ? std::optional<std::int64_t>(to_ns(*from)) : std::nullopt);
    s.bind_optional(2, to ? std::optional<std::int64_t>(to_ns(*to)) : std::nullopt);
}

constexpr const char* kWindow = "(?1 IS NULL OR capture_start_ns >= ?1) AND (?2 IS NULL OR capture_start_ns < ?2)";

}  // namespace

const char* to_string(ProbeStatus s) { return s == ProbeStatus::ok ? "ok" : "missing"; }

Catalog::Catalog(const std::filesystem::path& db_path) : path_(db_path) {
    const int rc =
        sqlite3_open_v2(path_.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
        const std::string message = db_ ? sqlite3_errmsg(db_) : "out of memory";
        sqlite3_close(db_);
        db_ = nullptr;
        throw StorageError("catalog " + path_.string() + ": cannot open: " + message);
    }
    try {
        sqlite3_extended_result_codes(db_, 1);
        // Another process (sqlite3 CLI, a backup) may hold a lock for a moment.
        sqlite3_busy_timeout(db_, 5000);
        {
            Statement wal(db_, "PRAGMA journal_mode = WAL", path_);
            if (!wal.step() || wal.text(0) != "wal")
                throw StorageError("catalog " + path_.string() + ": cannot switch to WAL journal mode");
        }
        // FULL: each commit fsyncs the WAL, so a committed row survives power loss. It costs one
        // fsync per probe (about one a minute): nothing next to the EXR's own fsyncs.
        exec("PRAGMA synchronous = FULL");
        exec("PRAGMA foreign_keys = ON");
        migrate();
    } catch (...) {
        sqlite3_close(db_);
        db_ = nullptr;
        throw;
    }
}

Catalog::~Catalog() {
    if (db_ != nullptr) sqlite3_close(db_);
}

void Catalog::exec(const char* sql) const {
    char* error = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &error) != SQLITE_OK) {
        const int primary = sqlite3_extended_errcode(db_) & 0xff;
        const std::string message = "catalog " + path_.string() + ": " + (error ? error : "error");
        sqlite3_free(error);
        if (primary == SQLITE_FULL) throw StorageFullError(message);
        if (primary == SQLITE_CORRUPT || primary == SQLITE_NOTADB) throw CatalogCorruptError(message);
        throw StorageError(message);
    }
}

int Catalog::schema_version() const {
    std::lock_guard lock(mutex_);
    Statement s(db_, "PRAGMA user_version", path_);
    return s.step() ? static_cast<int>(s.int64(0)) : 0;
}

void Catalog::migrate() {
    int version = 0;
    {
        Statement s(db_, "PRAGMA user_version", path_);
        if (s.step()) version = static_cast<int>(s.int64(0));
    }
    if (version > kCatalogSchemaVersion)
        throw StorageError("catalog " + path_.string() + ": schema version " + std::to_string(version) +
                           " is newer than this build understands (" + std::to_string(kCatalogSchemaVersion) + ")");
    for (const auto& m : kMigrations) {
        if (m.version <= version) continue;
        Transaction tx(db_, path_);
        exec(m.sql);
        exec(("PRAGMA user_version = " + std::to_string(m.version)).c_str());
        tx.commit();
        spdlog::info("event=catalog_migrated path={} from_version={} to_version={}", path_.string(), version,
                     m.version);
        version = m.version;
    }
}

std::string Catalog::quick_check() const {
    std::lock_guard lock(mutex_);
    Statement s(db_, "PRAGMA quick_check", path_);
    std::string result;
    int lines = 0;
    while (s.step() && lines < 10) {
        if (!result.empty()) result += "; ";
        result += s.text(0);
        ++lines;
    }
    return result;
}

std::int64_t Catalog::insert_probe(const ProbeRow& row) {
    std::lock_guard lock(mutex_);
    Transaction tx(db_, path_);
    nlohmann::json flags = row.flags;
    Statement s(db_,
                "INSERT INTO probes (capture_start_ns, capture_end_ns, capture_start_utc, site_latitude_deg, "
                "site_longitude_deg, site_elevation_m, strategy, calibration_id, camera_backend, camera_model, "
                "simulated, flags, frame_count, exr_path, jpeg_path, exr_byte_size, jpeg_byte_size, exr_sha256, "
                "sun_azimuth_deg, sun_elevation_deg, motion_dropped_samples, status) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                path_);
    s.bind(1, to_ns(row.capture_start))
        .bind(2, to_ns(row.capture_end))
        .bind(3, format_iso8601_utc(row.capture_start))
        .bind(4, row.site.latitude_deg)
        .bind(5, row.site.longitude_deg)
        .bind(6, row.site.elevation_m)
        .bind(7, row.strategy)
        .bind(8, row.calibration_id)
        .bind(9, row.camera_backend)
        .bind(10, row.camera_model)
        .bind(11, std::int64_t{row.simulated ? 1 : 0})
        .bind(12, flags.dump())
        .bind(13, std::int64_t{row.frame_count})
        .bind(14, row.exr_path)
        .bind(15, row.jpeg_path)
        .bind(16, static_cast<std::int64_t>(row.exr_byte_size))
        .bind(17, static_cast<std::int64_t>(row.jpeg_byte_size))
        .bind(18, row.exr_sha256)
        .bind(19, row.sun_azimuth_deg)
        .bind(20, row.sun_elevation_deg)
        .bind(21, static_cast<std::int64_t>(row.motion_dropped_samples))
        .bind(22, std::string(to_string(row.status)));
    s.run();
    const std::int64_t id = sqlite3_last_insert_rowid(db_);
    for (const auto& f : row.frames) {
        Statement fs(db_,
                     "INSERT INTO frames (probe_id, frame_index, f_number, shutter_s, iso, exposure_start_ns, "
                     "exposure_end_ns, saturated_sky_fraction, underexposed_sky_fraction, reason, raw_path, "
                     "raw_byte_size) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                     path_);
        fs.bind(1, id)
            .bind(2, std::int64_t{f.index})
            .bind(3, f.settings.f_number)
            .bind(4, f.settings.shutter_s)
            .bind(5, std::int64_t{f.settings.iso})
            .bind(6, to_ns(f.exposure_start))
            .bind(7, to_ns(f.exposure_end))
            .bind(8, f.saturated_sky_fraction)
            .bind(9, f.underexposed_sky_fraction)
            .bind(10, f.reason)
            .bind_optional(11, f.raw_path)
            .bind(12, static_cast<std::int64_t>(f.raw_byte_size));
        fs.run();
    }
    tx.commit();
    return id;
}

void Catalog::record_failure(UtcTime time, const std::string& reason) {
    std::lock_guard lock(mutex_);
    Statement s(db_, "INSERT INTO failures (time_ns, time_utc, reason) VALUES (?, ?, ?)", path_);
    s.bind(1, to_ns(time)).bind(2, format_iso8601_utc(time)).bind(3, reason);
    s.run();
}

std::optional<ProbeRow> Catalog::latest() const {
    std::lock_guard lock(mutex_);
    Statement s(db_, select_probes("WHERE status = 'ok' ORDER BY capture_start_ns DESC, id DESC LIMIT 1").c_str(),
                path_);
    return first_probe_with_frames(s, db_, path_);
}

std::optional<ProbeRow> Catalog::by_id(std::int64_t id) const {
    std::lock_guard lock(mutex_);
    Statement s(db_, select_probes("WHERE id = ?").c_str(), path_);
    s.bind(1, id);
    return first_probe_with_frames(s, db_, path_);
}

std::optional<ProbeRow> Catalog::by_exr_path(const std::string& relative_path) const {
    std::lock_guard lock(mutex_);
    Statement s(db_, select_probes("WHERE exr_path = ?").c_str(), path_);
    s.bind(1, relative_path);
    return first_probe_with_frames(s, db_, path_);
}

ProbePage Catalog::list(const ProbeQuery& query) const {
    if (query.limit < 1 || query.limit > kMaxPageLimit)
        throw std::invalid_argument("limit must be between 1 and " + std::to_string(kMaxPageLimit) + ", not " +
                                    std::to_string(query.limit));
    std::optional<std::int64_t> after_start, after_id;
    if (query.cursor) {
        const auto [start, id] = decode_cursor(*query.cursor);
        after_start = start;
        after_id = id;
    }
    std::lock_guard lock(mutex_);
    Statement s(db_,
                select_probes(std::string("WHERE ") + kWindow +
                              " AND (?3 IS NULL OR (capture_start_ns, id) > (?3, ?4))"
                              " AND (?5 = 1 OR status = 'ok')"
                              " ORDER BY capture_start_ns, id LIMIT ?6")
                    .c_str(),
                path_);
    bind_window(s, query.from, query.to);
    s.bind_optional(3, after_start).bind_optional(4, after_id);
    s.bind(5, std::int64_t{query.include_missing ? 1 : 0});
    s.bind(6, std::int64_t{query.limit} + 1);
    ProbePage page;
    while (s.step()) page.probes.push_back(read_probe(s));
    if (static_cast<int>(page.probes.size()) > query.limit) {
        page.probes.resize(static_cast<std::size_t>(query.limit));
        const ProbeRow& last = page.probes.back();
        page.next_cursor = encode_cursor(to_ns(last.capture_start), last.id);
    }
    return page;
}

std::int64_t Catalog::count(std::optional<UtcTime> from, std::optional<UtcTime> to) const {
    std::lock_guard lock(mutex_);
    Statement s(db_, (std::string("SELECT count(*) FROM probes WHERE ") + kWindow).c_str(), path_);
    bind_window(s, from, to);
    return s.step() ? s.int64(0) : 0;
}

std::vector<DayCount> Catalog::counts_per_utc_day(std::optional<UtcTime> from, std::optional<UtcTime> to) const {
    std::lock_guard lock(mutex_);
    // Floor division so instants before 1970 land on the right day too.
    Statement s(db_,
                (std::string("SELECT date((capture_start_ns - ((capture_start_ns % 1000000000) + 1000000000) % "
                             "1000000000) / 1000000000, 'unixepoch') AS day, count(*) FROM probes WHERE ") +
                 kWindow + " GROUP BY day ORDER BY day")
                    .c_str(),
                path_);
    bind_window(s, from, to);
    std::vector<DayCount> out;
    while (s.step()) out.push_back({s.text(0), s.int64(1)});
    return out;
}

std::vector<FailureRow> Catalog::failures(std::optional<UtcTime> from, std::optional<UtcTime> to, int limit) const {
    std::lock_guard lock(mutex_);
    Statement s(db_,
                "SELECT id, time_ns, reason FROM failures WHERE (?1 IS NULL OR time_ns >= ?1) AND "
                "(?2 IS NULL OR time_ns < ?2) ORDER BY time_ns DESC, id DESC LIMIT ?3",
                path_);
    bind_window(s, from, to);
    s.bind(3, std::int64_t{limit});
    std::vector<FailureRow> out;
    while (s.step()) out.push_back({s.int64(0), from_ns(s.int64(1)), s.text(2)});
    return out;
}

CatalogTotals Catalog::totals() const {
    std::lock_guard lock(mutex_);
    CatalogTotals t;
    {
        Statement s(db_,
                    "SELECT count(*), coalesce(sum(status = 'missing'), 0), coalesce(sum(exr_byte_size), 0), "
                    "coalesce(sum(jpeg_byte_size), 0) FROM probes",
                    path_);
        if (s.step()) {
            t.probes = s.int64(0);
            t.missing_probes = s.int64(1);
            t.exr_bytes = static_cast<std::uint64_t>(s.int64(2));
            t.jpeg_bytes = static_cast<std::uint64_t>(s.int64(3));
        }
    }
    {
        Statement s(db_, "SELECT count(*), coalesce(sum(raw_byte_size), 0) FROM frames", path_);
        if (s.step()) {
            t.frames = s.int64(0);
            t.raw_bytes = static_cast<std::uint64_t>(s.int64(1));
        }
    }
    {
        Statement s(db_, "SELECT count(*) FROM failures", path_);
        if (s.step()) t.failures = s.int64(0);
    }
    return t;
}

std::vector<ProbeRow> Catalog::all_probes() const {
    std::lock_guard lock(mutex_);
    Statement s(db_, select_probes("ORDER BY capture_start_ns, id").c_str(), path_);
    std::vector<ProbeRow> out;
    while (s.step()) out.push_back(read_probe(s));
    return out;
}

void Catalog::set_status(std::int64_t id, ProbeStatus status) {
    std::lock_guard lock(mutex_);
    Statement s(db_, "UPDATE probes SET status = ? WHERE id = ?", path_);
    s.bind(1, std::string(to_string(status))).bind(2, id);
    s.run();
}

void Catalog::set_exr_file(std::int64_t id, std::uint64_t exr_byte_size, const std::string& exr_sha256) {
    std::lock_guard lock(mutex_);
    Statement s(db_, "UPDATE probes SET exr_byte_size = ?, exr_sha256 = ? WHERE id = ?", path_);
    s.bind(1, static_cast<std::int64_t>(exr_byte_size)).bind(2, exr_sha256).bind(3, id);
    s.run();
}

void Catalog::delete_probe(std::int64_t id) {
    std::lock_guard lock(mutex_);
    Statement s(db_, "DELETE FROM probes WHERE id = ?", path_);
    s.bind(1, id);
    s.run();
}

std::vector<ProbeRow> Catalog::probes_without_products(int limit) const {
    std::lock_guard lock(mutex_);
    Statement s(db_,
                select_probes("WHERE status = 'ok' AND id NOT IN (SELECT probe_id FROM products WHERE products_json IS "
                              "NOT NULL) ORDER BY capture_start_ns, id LIMIT ?")
                    .c_str(),
                path_);
    s.bind(1, std::int64_t{limit});
    std::vector<ProbeRow> out;
    while (s.step()) out.push_back(read_probe(s));
    return out;
}

std::vector<ProbeRow> Catalog::oldest_probes(int limit) const {
    std::lock_guard lock(mutex_);
    Statement s(db_, select_probes("ORDER BY capture_start_ns, id LIMIT ?").c_str(), path_);
    s.bind(1, std::int64_t{limit});
    std::vector<ProbeRow> out;
    while (s.step()) out.push_back(read_probe(s));
    return out;
}

std::optional<UtcTime> Catalog::nth_newest_capture_day(int n) const {
    std::lock_guard lock(mutex_);
    constexpr std::int64_t kDayNs = 86'400'000'000'000;
    Statement s(db_,
                "SELECT DISTINCT capture_start_ns / ?1 AS day FROM probes WHERE capture_start_ns >= 0 "
                "ORDER BY day DESC LIMIT 1 OFFSET ?2",
                path_);
    s.bind(1, kDayNs).bind(2, std::int64_t{n - 1});
    if (!s.step()) return std::nullopt;
    return from_ns(s.int64(0) * kDayNs);
}

std::vector<Catalog::RawRef> Catalog::oldest_raws(int limit) const {
    std::lock_guard lock(mutex_);
    Statement s(db_,
                "SELECT f.probe_id, f.frame_index, f.raw_path, f.raw_byte_size, p.capture_start_ns FROM frames f "
                "JOIN probes p ON p.id = f.probe_id WHERE f.raw_path IS NOT NULL "
                "ORDER BY p.capture_start_ns, p.id, f.frame_index LIMIT ?",
                path_);
    s.bind(1, std::int64_t{limit});
    std::vector<RawRef> out;
    while (s.step())
        out.push_back({s.int64(0), static_cast<int>(s.int64(1)), s.text(2), static_cast<std::uint64_t>(s.int64(3)),
                       from_ns(s.int64(4))});
    return out;
}

void Catalog::clear_raw(std::int64_t probe_id, int frame_index) {
    std::lock_guard lock(mutex_);
    Statement s(db_, "UPDATE frames SET raw_path = NULL, raw_byte_size = 0 WHERE probe_id = ? AND frame_index = ?",
                path_);
    s.bind(1, probe_id).bind(2, std::int64_t{frame_index});
    s.run();
}

std::vector<std::string> Catalog::all_raw_paths() const {
    std::lock_guard lock(mutex_);
    Statement s(db_, "SELECT raw_path FROM frames WHERE raw_path IS NOT NULL", path_);
    std::vector<std::string> out;
    while (s.step()) out.push_back(s.text(0));
    return out;
}

void create_catalog_at_version(const std::filesystem::path& db_path, int version) {
    sqlite3* db = nullptr;
    if (sqlite3_open(db_path.c_str(), &db) != SQLITE_OK) {
        sqlite3_close(db);
        throw StorageError("cannot create " + db_path.string());
    }
    std::string error;
    for (const auto& m : kMigrations) {
        if (m.version > version) break;
        char* message = nullptr;
        const std::string sql = std::string(m.sql) + "PRAGMA user_version = " + std::to_string(m.version) + ";";
        if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &message) != SQLITE_OK) {
            error = message ? message : "error";
            sqlite3_free(message);
            break;
        }
    }
    sqlite3_close(db);
    if (!error.empty()) throw StorageError("creating " + db_path.string() + ": " + error);
}

}  // namespace skyprobe
