#include "skyprobe/storage/archive.hpp"

#include <algorithm>
#include <cerrno>
#include <limits>
#include <set>
#include <system_error>

#include <spdlog/spdlog.h>

#include "skyprobe/capture/raw_io.hpp"
#include "skyprobe/storage/exr_rewrite.hpp"

namespace skyprobe {

namespace fs = std::filesystem;

namespace {

bool is_disk_full_errno(int e) { return e == ENOSPC || e == EDQUOT || e == EFBIG; }

bool is_disk_full_error(const std::exception& e) {
    if (dynamic_cast<const StorageFullError*>(&e) != nullptr) return true;
    const auto* se = dynamic_cast<const std::system_error*>(&e);
    return se != nullptr && is_disk_full_errno(se->code().value());
}

bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool is_temp_name(const std::string& filename) { return filename.find(kTempMarker) != std::string::npos; }

std::string relative_to(const fs::path& base, const fs::path& p) { return p.lexically_relative(base).generic_string(); }

// Creates missing directories and fsyncs each new one's parent, so a new day directory survives a
// crash together with the file renamed into it.
void create_directories_durably(const fs::path& dir) {
    std::vector<fs::path> created;
    for (fs::path p = dir; !p.empty() && !fs::exists(p); p = p.parent_path()) created.push_back(p);
    fs::create_directories(dir);
    for (const auto& p : created) fsync_directory(p.parent_path());
}

// root/relative, refused (StorageError) when a symlink on the way leads out of the data directory.
fs::path beneath_or_throw(const fs::path& root, const std::string& relative) {
    fs::path p = root / relative;
    if (!resolves_beneath(root, p)) {
        spdlog::error("event=archive_symlink_refused path={}", relative);
        throw StorageError("archive: " + relative + " resolves outside the data directory " + root.string() +
                           " (a symlink on the way leads out of it); not followed");
    }
    return p;
}

ProbeRow row_from_metadata(const ProbeMetadata& m) {
    ProbeRow r;
    r.capture_start = m.capture_start;
    r.capture_end = m.capture_end;
    r.site = m.site;
    r.strategy = m.strategy;
    r.calibration_id = m.calibration_id;
    r.camera_backend = m.camera.backend;
    r.camera_model = m.camera.model;
    r.simulated = m.camera.simulated;
    r.flags = m.flags;
    r.frame_count = static_cast<int>(m.frames.size());
    r.sun_azimuth_deg = m.sun.azimuth_deg;
    r.sun_elevation_deg = m.sun.elevation_deg;
    r.motion_dropped_samples = m.motion_dropped_samples;
    for (std::size_t i = 0; i < m.frames.size(); ++i) {
        const FrameRecord& f = m.frames[i];
        FrameRow fr;
        static_cast<FrameRecord&>(fr) = f;
        fr.index = static_cast<int>(i);
        r.frames.push_back(std::move(fr));
    }
    return r;
}

std::uint64_t file_size_or_zero(const fs::path& p) {
    std::error_code ec;
    const auto size = fs::file_size(p, ec);
    return ec ? 0 : static_cast<std::uint64_t>(size);
}

}  // namespace

const char* to_string(StoreStatus s) {
    switch (s) {
        case StoreStatus::stored:
            return "stored";
        case StoreStatus::disk_full:
            return "disk_full";
        case StoreStatus::failed:
            return "failed";
    }
    return "failed";
}

Archive::Archive(ArchiveOptions options) : options_(std::move(options)) {
    if (options_.data_dir.empty()) throw StorageError("archive: no data directory given");
    if (!options_.io) options_.io = make_posix_storage_io();
    if (!options_.free_space) options_.free_space = make_statvfs_free_space_probe();
    try {
        create_directories_durably(options_.data_dir);
    } catch (const std::exception& e) {
        throw StorageError("archive: cannot create data directory " + options_.data_dir.string() + ": " + e.what());
    }
    lock_ = std::make_unique<ArchiveLock>(options_.data_dir);
    recovery_ = recover();
}

Archive::~Archive() {
    catalog_.reset();
    lock_.reset();  // after the catalog is closed
}

fs::path Archive::absolute_path(const std::string& relative_path) const {
    if (!is_safe_relative_path(relative_path))
        throw std::invalid_argument("not an archive path: \"" + relative_path.substr(0, 200) + "\"");
    return beneath_or_throw(options_.data_dir, relative_path);
}

void Archive::remove_quietly(const fs::path& p) const {
    try {
        options_.io->remove_file(p);
    } catch (const std::exception& e) {
        spdlog::warn("event=archive_remove_failed path={} error=\"{}\"", p.string(), e.what());
    }
}

std::uint64_t Archive::free_bytes() const { return options_.free_space->free_bytes(options_.data_dir); }

StorageHealth Archive::health_from(std::uint64_t free) const {
    StorageHealth h;
    h.free_bytes = free;
    h.min_free_bytes = options_.min_free_bytes;
    std::lock_guard lock(health_mutex_);
    h.degraded = free < options_.min_free_bytes || last_store_full_;
    if (h.degraded) h.reason = "disk_full";
    return h;
}

StorageHealth Archive::health() const {
    std::uint64_t free = 0;
    try {
        free = free_bytes();
    } catch (const std::exception& e) {
        spdlog::warn("event=free_space_unknown data_dir={} error=\"{}\"", options_.data_dir.string(), e.what());
    }
    return health_from(free);
}

// ---------------------------------------------------------------------------------------------
// Recovery

void Archive::open_catalog(RecoveryReport& report) {
    const fs::path db_path = options_.data_dir / kCatalogFileName;
    std::string problem;
    try {
        catalog_ = std::make_unique<Catalog>(db_path);
        report.quick_check = catalog_->quick_check();
        if (report.quick_check != "ok") problem = report.quick_check;
    } catch (const CatalogCorruptError& e) {
        problem = e.what();
        report.quick_check = problem;
    }
    if (problem.empty()) return;

    // Keep the damaged file for a post-mortem; the new catalog is rebuilt from the EXR headers.
    catalog_.reset();
    report.catalog_was_corrupt = true;
    fs::path aside;
    for (int n = 1;; ++n) {
        aside = db_path;
        aside += ".corrupt." + std::to_string(n);
        if (!fs::exists(aside)) break;
    }
    fs::rename(db_path, aside);
    for (const char* suffix : {"-wal", "-shm"}) {
        fs::path side = db_path;
        side += suffix;
        if (fs::exists(side)) {
            fs::path side_aside = aside;
            side_aside += suffix;
            fs::rename(side, side_aside);
        }
    }
    report.corrupt_catalog_moved_to = aside;
    spdlog::error("event=catalog_corrupt path={} moved_to={} problem=\"{}\"", db_path.string(), aside.string(),
                  problem);
    catalog_ = std::make_unique<Catalog>(db_path);
}

void Archive::index_existing_file(const std::string& exr_relative, RecoveryReport& report) {
    const fs::path exr = options_.data_dir / exr_relative;
    ProbeRow row;
    try {
        row = row_from_metadata(read_probe_metadata(exr));
        row.exr_path = exr_relative;
        row.exr_byte_size = file_size_or_zero(exr);
        row.exr_sha256 = sha256_file_hex(exr);
        const std::string jpeg_relative = preview_relative_path(exr_relative);
        const fs::path jpeg = options_.data_dir / jpeg_relative;
        if (!fs::exists(jpeg)) {
            // A preview is a convenience: failing to rebuild it must not keep the probe unindexed
            // (the next recovery tries again).
            try {
                const Probe probe = read_probe_exr(exr);
                options_.io->write_file_atomic(
                    jpeg, encode_preview_jpeg(probe, options_.preview_width_px, options_.preview_jpeg_quality));
                ++report.previews_regenerated;
            } catch (const std::exception& e) {
                spdlog::error("event=preview_regeneration_failed path={} error=\"{}\"", jpeg_relative, e.what());
            }
        }
        row.jpeg_path = jpeg_relative;
        row.jpeg_byte_size = file_size_or_zero(jpeg);
        for (auto& frame : row.frames) {
            const std::string raw_relative = raw_relative_path_for(exr_relative, frame.index);
            const fs::path raw = options_.data_dir / raw_relative;
            if (fs::exists(raw)) {
                frame.raw_path = raw_relative;
                frame.raw_byte_size = file_size_or_zero(raw);
            }
        }
    } catch (const std::exception& e) {
        ++report.reindex_failed;
        spdlog::error("event=reindex_failed path={} error=\"{}\"", exr.string(), e.what());
        return;
    }
    row.id = catalog_->insert_probe(row);
    ++report.reindexed;
    spdlog::warn("event=probe_reindexed id={} path={}", row.id, exr_relative);
}

void Archive::reconcile(RecoveryReport& report) {
    const fs::path& root = options_.data_dir;
    std::vector<std::string> exr_files;
    std::vector<std::string> raw_files;
    for (const char* top : {"probes", "raws"}) {
        const fs::path dir = root / top;
        if (!fs::exists(dir)) continue;
        for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it) {
            if (!it->is_regular_file()) continue;
            const std::string name = it->path().filename().string();
            if (is_temp_name(name)) {
                remove_quietly(it->path());
                ++report.temp_files_removed;
                spdlog::warn("event=temp_file_removed path={}", it->path().string());
            } else if (std::string(top) == "probes" && ends_with(name, ".exr")) {
                exr_files.push_back(relative_to(root, it->path()));
            } else if (std::string(top) == "raws") {
                raw_files.push_back(relative_to(root, it->path()));
            }
        }
    }

    std::set<std::string> indexed;
    for (const ProbeRow& row : catalog_->all_probes()) {
        indexed.insert(row.exr_path);
        const bool exists = fs::exists(root / row.exr_path);
        if (!exists && row.status == ProbeStatus::ok) {
            catalog_->set_status(row.id, ProbeStatus::missing);
            ++report.marked_missing;
            spdlog::warn("event=probe_missing id={} path={}", row.id, row.exr_path);
        } else if (exists && row.status == ProbeStatus::missing) {
            catalog_->set_status(row.id, ProbeStatus::ok);
            ++report.restored;
            spdlog::warn("event=probe_restored id={} path={}", row.id, row.exr_path);
        }
        if (exists && !row.jpeg_path.empty() && !fs::exists(root / row.jpeg_path)) {
            try {
                options_.io->write_file_atomic(
                    root / row.jpeg_path,
                    encode_preview_jpeg(read_probe_exr(root / row.exr_path), options_.preview_width_px,
                                        options_.preview_jpeg_quality));
                ++report.previews_regenerated;
            } catch (const std::exception& e) {
                spdlog::error("event=preview_regeneration_failed path={} error=\"{}\"", row.jpeg_path, e.what());
            }
        }
    }
    std::sort(exr_files.begin(), exr_files.end());
    for (const auto& exr : exr_files)
        if (!indexed.count(exr)) index_existing_file(exr, report);

    // Raw frames: forget references to vanished files, delete files nobody refers to.
    std::set<std::string> referenced;
    for (const std::string& raw : catalog_->all_raw_paths()) referenced.insert(raw);
    for (const auto& ref : catalog_->oldest_raws(std::numeric_limits<int>::max())) {
        if (!fs::exists(root / ref.raw_path)) {
            catalog_->clear_raw(ref.probe_id, ref.frame_index);
            referenced.erase(ref.raw_path);
            ++report.raws_forgotten;
        }
    }
    for (const auto& raw : raw_files) {
        if (referenced.count(raw)) continue;
        remove_quietly(root / raw);
        ++report.orphan_raws_removed;
        spdlog::warn("event=orphan_raw_removed path={}", raw);
    }
}

RecoveryReport Archive::recover() {
    std::lock_guard lock(write_mutex_);
    RecoveryReport report;
    if (!catalog_) {
        open_catalog(report);
    } else {
        report.quick_check = catalog_->quick_check();
    }
    // Before reconcile removes temporary files: an interrupted rewrite's new file may be one.
    report.exr_rewrite = resolve_exr_rewrite_journal(*catalog_, options_.data_dir, *options_.io);
    reconcile(report);
    spdlog::log(report.repaired_anything() ? spdlog::level::warn : spdlog::level::info,
                "event=archive_recovered data_dir={} quick_check=\"{}\" catalog_was_corrupt={} reindexed={} "
                "reindex_failed={} marked_missing={} restored={} temp_files_removed={} previews_regenerated={} "
                "raws_forgotten={} orphan_raws_removed={} exr_rewrite={}",
                options_.data_dir.string(), report.quick_check, report.catalog_was_corrupt, report.reindexed,
                report.reindex_failed, report.marked_missing, report.restored, report.temp_files_removed,
                report.previews_regenerated, report.raws_forgotten, report.orphan_raws_removed,
                to_string(report.exr_rewrite));
    return report;
}

// ---------------------------------------------------------------------------------------------
// Storing

ProbeRow Archive::store_probe(const Probe& probe, const std::vector<RawFrame>* raws) {
    std::lock_guard lock(write_mutex_);
    try {
        ProbeRow row = store_locked(probe, raws);
        std::lock_guard health_lock(health_mutex_);
        last_store_full_ = false;
        return row;
    } catch (const StorageFullError&) {
        std::lock_guard health_lock(health_mutex_);
        last_store_full_ = true;
        throw;
    }
}

ProbeRow Archive::store_locked(const Probe& probe, const std::vector<RawFrame>* raws) {
    const ProbeMetadata& m = probe.metadata;
    const bool keep_raws = options_.keep_raw_days > 0 && raws != nullptr;
    if (keep_raws && raws->size() != m.frames.size())
        throw StorageError("archive: " + std::to_string(raws->size()) + " raw frames given for a probe of " +
                           std::to_string(m.frames.size()) + " frames");

    std::string exr_relative;
    for (int duplicate = 0;; ++duplicate) {
        exr_relative = probe_exr_relative_path(m.capture_start, duplicate);
        if (!fs::exists(options_.data_dir / exr_relative) && !catalog_->by_exr_path(exr_relative)) break;
    }
    ProbeRow row = row_from_metadata(m);
    row.exr_path = exr_relative;
    row.jpeg_path = preview_relative_path(exr_relative);
    const fs::path exr = beneath_or_throw(options_.data_dir, row.exr_path);
    const fs::path jpeg = beneath_or_throw(options_.data_dir, row.jpeg_path);

    std::vector<fs::path> written;
    bool files_durable = false;
    try {
        create_directories_durably(exr.parent_path());
        written.push_back(exr);
        options_.io->write_exr(probe, exr);
        row.exr_byte_size = file_size_or_zero(exr);
        row.exr_sha256 = sha256_file_hex(exr);

        written.push_back(jpeg);
        const auto preview = encode_preview_jpeg(probe, options_.preview_width_px, options_.preview_jpeg_quality);
        options_.io->write_file_atomic(jpeg, preview);
        row.jpeg_byte_size = preview.size();

        if (keep_raws) {
            for (std::size_t i = 0; i < raws->size(); ++i) {
                const std::string raw_relative = raw_relative_path_for(exr_relative, static_cast<int>(i));
                const fs::path raw = beneath_or_throw(options_.data_dir, raw_relative);
                if (i == 0) create_directories_durably(raw.parent_path());
                const auto bytes = encode_dng((*raws)[i]);
                written.push_back(raw);
                options_.io->write_file_atomic(raw, bytes);
                row.frames[i].raw_path = raw_relative;
                row.frames[i].raw_byte_size = bytes.size();
            }
        }
        // Files are durable; only now does the catalog learn about them.
        files_durable = true;
        row.id = catalog_->insert_probe(row);
    } catch (const std::exception& e) {
        const bool full_error = is_disk_full_error(e);
        if (files_durable && !full_error) {
            // The probe is safe on disk; only its row is missing (a busy or failing catalog).
            // Start-up's reconcile indexes an EXR without a row, so deleting it would lose the probe.
            spdlog::error("event=catalog_insert_failed path={} files_kept=true error=\"{}\"", exr_relative, e.what());
            throw StorageError("archive: probe " + exr_relative +
                               " is on disk but its catalog row was not written (" + e.what() +
                               "); its files are kept and indexed at the next start");
        }
        for (const auto& p : written) remove_quietly(p);
        // A writer that failed half-way may have left its temporary file beside the target.
        std::error_code ec;
        for (const auto& p : written)
            for (auto it = fs::directory_iterator(p.parent_path(), ec); !ec && it != fs::directory_iterator(); ++it) {
                const std::string name = it->path().filename().string();
                if (is_temp_name(name) && name.find(p.stem().string()) != std::string::npos) remove_quietly(it->path());
            }
        bool full = full_error;
        if (!full) {
            // Writers such as the EXR library do not always keep errno: judge by the free space,
            // with room for an uncompressed float probe.
            const std::uint64_t needed =
                static_cast<std::uint64_t>(probe.width_px) * static_cast<std::uint64_t>(probe.height_px) * 16U;
            try {
                full = free_bytes() < needed;
            } catch (const std::exception&) {
            }
        }
        const std::string message = "archive: storing probe " + exr_relative + " failed: " + e.what();
        spdlog::error("event=store_failed path={} disk_full={} error=\"{}\"", exr_relative, full, e.what());
        if (full) throw StorageFullError(message);
        throw StorageError(message);
    }
    spdlog::info("event=probe_stored id={} path={} exr_bytes={} jpeg_bytes={} frames={} simulated={}", row.id,
                 row.exr_path, row.exr_byte_size, row.jpeg_byte_size, row.frame_count, row.simulated);
    return row;
}

StoreOutcome Archive::try_store_probe(const Probe& probe, const std::vector<RawFrame>* raws) noexcept {
    StoreOutcome outcome;
    // The probe's own end time stands in for "now" for the age limit: it comes from the daemon's clock.
    const UtcTime now = probe.metadata.capture_end;
    try {
        if (health().free_bytes < options_.min_free_bytes) enforce_retention(now);
        try {
            outcome.row = store_probe(probe, raws);
        } catch (const StorageFullError& e) {
            spdlog::warn("event=store_retry_after_retention error=\"{}\"", e.what());
            enforce_retention(now);
            outcome.row = store_probe(probe, raws);
        }
        outcome.status = StoreStatus::stored;
    } catch (const StorageFullError& e) {
        outcome.status = StoreStatus::disk_full;
        outcome.error = e.what();
    } catch (const std::exception& e) {
        outcome.status = StoreStatus::failed;
        outcome.error = e.what();
    } catch (...) {
        outcome.status = StoreStatus::failed;
        outcome.error = "archive: unknown error while storing a probe";
    }
    return outcome;
}

void Archive::record_failure(UtcTime time, const std::string& reason) noexcept {
    try {
        // The catalog serialises its own statements, and catalog_ is only ever set in the
        // constructor: no need to queue behind a store that is writing files.
        catalog_->record_failure(time, reason);
    } catch (const std::exception& e) {
        spdlog::error("event=record_failure_failed reason=\"{}\" error=\"{}\"", reason, e.what());
    }
}

bool Archive::verify_checksum(const ProbeRow& row) const {
    const fs::path exr = options_.data_dir / row.exr_path;
    if (!resolves_beneath(options_.data_dir, exr) || !fs::exists(exr)) return false;
    return sha256_file_hex(exr) == row.exr_sha256;
}

// ---------------------------------------------------------------------------------------------
// Retention

void Archive::delete_probe_files(const ProbeRow& row, std::uint64_t& bytes_freed) {
    const fs::path root = options_.data_dir;
    std::vector<std::string> paths = {row.exr_path, row.jpeg_path};
    if (const auto full = catalog_->by_id(row.id))
        for (const auto& f : full->frames)
            if (f.raw_path) paths.push_back(*f.raw_path);
    for (const auto& rel : paths) {
        if (rel.empty()) continue;
        if (!resolves_beneath(root, root / rel)) {
            spdlog::error("event=archive_symlink_refused path={} action=delete", rel);
            continue;  // never delete a file outside the data directory
        }
        bytes_freed += file_size_or_zero(root / rel);
        remove_quietly(root / rel);
        std::error_code ec;
        fs::remove((root / rel).parent_path(), ec);  // only succeeds on an empty day directory
    }
}

RetentionReport Archive::enforce_retention(UtcTime now) {
    std::lock_guard lock(write_mutex_);
    return retention_locked(now);
}

std::optional<RetentionReport> Archive::try_enforce_retention(UtcTime now) {
    std::unique_lock lock(write_mutex_, std::try_to_lock);
    if (!lock.owns_lock()) return std::nullopt;
    return retention_locked(now);
}

RetentionReport Archive::retention_locked(UtcTime now) {
    RetentionReport report;
    const fs::path root = options_.data_dir;
    constexpr int kBatch = 64;
    auto delete_raw = [&](const Catalog::RawRef& raw) {
        report.bytes_freed += file_size_or_zero(root / raw.raw_path);
        remove_quietly(root / raw.raw_path);
        catalog_->clear_raw(raw.probe_id, raw.frame_index);
        ++report.raws_deleted;
    };
    auto delete_probe = [&](const ProbeRow& row) {
        delete_probe_files(row, report.bytes_freed);
        catalog_->delete_probe(row.id);
        ++report.probes_deleted;
    };

    // Deletes, oldest first, what was captured before `cutoff`; `oldest` is asked again after each
    // batch, since the deletions change what it returns.
    auto delete_captured_before = [&](UtcTime cutoff, auto oldest, auto delete_one) {
        for (bool more = true; more;) {
            more = false;
            for (const auto& item : oldest(kBatch)) {
                if (item.capture_start >= cutoff) break;
                delete_one(item);
                more = true;
            }
        }
    };
    auto oldest_raws = [&](int n) { return catalog_->oldest_raws(n); };
    auto oldest_probes = [&](int n) { return catalog_->oldest_probes(n); };

    // Age limits first: raws beyond keep_raw_days (all of them when raws are no longer kept).
    delete_captured_before(now - std::chrono::days(options_.keep_raw_days), oldest_raws, delete_raw);
    if (options_.max_age_days) {
        // The clock alone cannot be trusted with deletions: after a forward jump (a roof PC that
        // booted without NTP, an RTC reset), "older than N days" would be the whole archive. A
        // probe goes only once the archive also holds N newer days of its own.
        UtcTime cutoff = now - std::chrono::days(*options_.max_age_days);
        const auto nth_day = catalog_->nth_newest_capture_day(*options_.max_age_days);
        cutoff = nth_day ? std::min(cutoff, *nth_day) : UtcTime::min();
        delete_captured_before(cutoff, oldest_probes, delete_probe);
    }

    // Then the free-space floor: oldest raws, then oldest probes, one at a time, while deleting
    // can restore it. When the archive is smaller than the shortfall, something else fills the
    // disk and deleting probes would empty the archive without reaching the floor: nothing is
    // deleted, the status says disk_full. The newest capture day is never deleted for space.
    std::uint64_t free = 0;
    try {
        free = free_bytes();
        const std::uint64_t shortfall = free < options_.min_free_bytes ? options_.min_free_bytes - free : 0;
        const std::uint64_t archive_bytes = catalog_->totals().total_bytes();
        if (shortfall > archive_bytes) {
            spdlog::warn("event=retention_floor_unreachable shortfall_bytes={} archive_bytes={} deleted=0", shortfall,
                         archive_bytes);
        } else {
            const std::optional<UtcTime> newest_day = catalog_->nth_newest_capture_day(1);
            while (free < options_.min_free_bytes) {
                if (const auto raws = catalog_->oldest_raws(1); !raws.empty()) {
                    delete_raw(raws.front());
                } else if (const auto probes = catalog_->oldest_probes(1);
                           !probes.empty() && newest_day && probes.front().capture_start < *newest_day) {
                    delete_probe(probes.front());
                } else {
                    break;
                }
                free = free_bytes();
            }
        }
    } catch (const std::exception& e) {
        spdlog::error("event=retention_failed data_dir={} error=\"{}\"", root.string(), e.what());
    }
    report.health = health_from(free);
    if (report.raws_deleted || report.probes_deleted)
        spdlog::info("event=retention raws_deleted={} probes_deleted={} bytes_freed={} free_bytes={} degraded={}",
                     report.raws_deleted, report.probes_deleted, report.bytes_freed, free, report.health.degraded);
    if (report.health.degraded)
        spdlog::warn("event=storage_degraded reason={} free_bytes={} min_free_bytes={}", report.health.reason, free,
                     options_.min_free_bytes);
    return report;
}

}  // namespace skyprobe
