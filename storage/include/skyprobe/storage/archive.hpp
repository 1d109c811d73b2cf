// The archive: probe files under the data directory by UTC date plus the SQLite catalog.
//
// Durability order for each probe: EXR (temporary file, fsync, rename, fsync dir), then the JPEG
// preview the same way, then raw frames, and only then the catalog rows in one transaction. A crash
// at any point leaves either a complete, indexed probe, or files without a row (re-indexed at the
// next start-up), or temporary files (removed at start-up). The catalog is never ahead of the files.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/camera.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/storage/archive_lock.hpp"
#include "skyprobe/storage/catalog.hpp"
#include "skyprobe/storage/exr_rewrite.hpp"
#include "skyprobe/storage/io.hpp"
#include "skyprobe/storage/paths.hpp"
#include "skyprobe/storage/preview.hpp"

namespace skyprobe {

struct ArchiveOptions {
    std::filesystem::path data_dir;
    std::uint64_t min_free_bytes = 5'000'000'000ULL;
    std::optional<int> max_age_days;  // empty: no age limit
    int keep_raw_days = 0;            // 0: raw frames are not written
    int preview_width_px = 512;
    int preview_jpeg_quality = 85;
    std::shared_ptr<StorageIo> io;               // null: the real file system
    std::shared_ptr<FreeSpaceProbe> free_space;  // null: statvfs on data_dir
};

// What start-up recovery found and repaired.
struct RecoveryReport {
    bool catalog_was_corrupt = false;
    std::string quick_check;  // SQLite's answer ("ok" or its complaint)
    std::optional<std::filesystem::path> corrupt_catalog_moved_to;
    int reindexed = 0;             // EXR files without rows, added from their headers
    int reindex_failed = 0;        // unreadable EXR files (left in place, logged)
    int marked_missing = 0;        // rows whose EXR is gone
    int restored = 0;              // rows marked missing whose file is back
    int temp_files_removed = 0;    // stray temporary files from interrupted writes
    int previews_regenerated = 0;  // missing JPEG previews rebuilt from the EXR
    int raws_forgotten = 0;        // raw paths in rows whose file is gone
    int orphan_raws_removed = 0;   // raw files no row refers to
    RewriteResolution exr_rewrite = RewriteResolution::none;  // an interrupted EXR rewrite's outcome
    bool repaired_anything() const {
        return catalog_was_corrupt || reindexed || marked_missing || restored || temp_files_removed ||
               previews_regenerated || raws_forgotten || orphan_raws_removed || exr_rewrite != RewriteResolution::none;
    }
};

struct StorageHealth {
    bool degraded = false;
    std::string reason;  // "" or "disk_full"
    std::uint64_t free_bytes = 0;
    std::uint64_t min_free_bytes = 0;
};

struct RetentionReport {
    int raws_deleted = 0;
    int probes_deleted = 0;
    std::uint64_t bytes_freed = 0;
    StorageHealth health;  // after the pass
};

enum class StoreStatus { stored, disk_full, failed };
const char* to_string(StoreStatus s);  // "stored", "disk_full", "failed"

struct StoreOutcome {
    StoreStatus status = StoreStatus::failed;
    std::optional<ProbeRow> row;  // set when stored
    std::string error;            // set otherwise; names the file and the cause
};

class Archive {
public:
    // Creates the data directory if needed, takes an exclusive lock on it (a second process on the
    // same archive is a StorageError), opens the catalog and runs recover(). A corrupt catalog is
    // moved aside and rebuilt from the files (see recovery_report()).
    explicit Archive(ArchiveOptions options);
    ~Archive();
    Archive(const Archive&) = delete;
    Archive& operator=(const Archive&) = delete;

    const std::filesystem::path& data_dir() const { return options_.data_dir; }
    const ArchiveOptions& options() const { return options_; }
    Catalog& catalog() { return *catalog_; }
    const Catalog& catalog() const { return *catalog_; }
    const RecoveryReport& recovery_report() const { return recovery_; }

    // quick_check + reconcile files and rows; logged. Safe to run again at any time (it takes
    // the archive's write lock).
    RecoveryReport recover();

    // Writes the probe's files and then its catalog rows. Raw frames are written only when
    // keep_raw_days > 0 and `raws` is given (one per frame, in order). Throws StorageFullError when
    // the disk is full, StorageError otherwise; either way no row is added and no partial or
    // temporary file is left behind. When only the catalog row fails (not for space), the
    // durable files are kept: start-up's reconcile indexes them.
    ProbeRow store_probe(const Probe& probe, const std::vector<RawFrame>* raws = nullptr);
    // For the capture loop: never throws. Makes room first when below the floor, retries once
    // after a full disk (running retention in between), and reports the outcome.
    StoreOutcome try_store_probe(const Probe& probe, const std::vector<RawFrame>* raws = nullptr) noexcept;
    // Records a failed capture attempt in the catalog (never throws; a failure is logged). Takes
    // only the catalog's own lock, never waits for a probe being stored.
    void record_failure(UtcTime time, const std::string& reason) noexcept;

    // Deletes raws older than keep_raw_days and probes older than max_age_days (by the clock and
    // by the archive's own days: N newer capture days must exist), then, while free space is below
    // the floor and deleting can restore it, the oldest raws first and then the oldest probes
    // (files, then rows), never the newest capture day's. `now` comes from the daemon's Clock.
    RetentionReport enforce_retention(UtcTime now);
    // The same, unless a store, retention or recovery holds the archive: then nothing is done and
    // the result is empty. For the capture loop, which must not wait for the archive writer.
    std::optional<RetentionReport> try_enforce_retention(UtcTime now);
    StorageHealth health() const;  // fresh free-space reading; degraded when below the floor

    std::filesystem::path absolute_path(const std::string& relative_path) const;
    // Re-reads the EXR and compares its SHA-256 with the row (maintenance, tests).
    bool verify_checksum(const ProbeRow& row) const;

private:
    void open_catalog(RecoveryReport& report);
    void reconcile(RecoveryReport& report);
    ProbeRow store_locked(const Probe& probe, const std::vector<RawFrame>* raws);
    RetentionReport retention_locked(UtcTime now);
    void delete_probe_files(const ProbeRow& row, std::uint64_t& bytes_freed);
    void remove_quietly(const std::filesystem::path& p) const;
    void index_existing_file(const std::string& exr_relative, RecoveryReport& report);
    std::uint64_t free_bytes() const;
    StorageHealth health_from(std::uint64_t free) const;

    ArchiveOptions options_;
    std::unique_ptr<Catalog> catalog_;
    RecoveryReport recovery_;
    mutable std::mutex write_mutex_;  // one writer: store, retention, recovery
    mutable std::mutex health_mutex_;
    bool last_store_full_ = false;  // the last store failed for lack of space
    std::unique_ptr<ArchiveLock> lock_;
};

}  // namespace skyprobe
