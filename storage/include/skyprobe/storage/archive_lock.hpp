// The one-process-per-archive lock: an exclusive flock on DATA_DIR/archive.lock, held for the
// lifetime of the object. The daemon's Archive holds it; so does every tool that writes to an
// archive (`skyprobe backfill`), so neither runs while the other does.
#pragma once

#include <filesystem>

namespace skyprobe {

inline constexpr const char* kArchiveLockFileName = "archive.lock";

class ArchiveLock {
public:
    // Throws StorageError naming the directory when another process holds the lock, or when the
    // lock file cannot be opened. The directory must exist.
    explicit ArchiveLock(const std::filesystem::path& data_dir);
    ~ArchiveLock();  // releases the lock
    ArchiveLock(const ArchiveLock&) = delete;
    ArchiveLock& operator=(const ArchiveLock&) = delete;

private:
    int fd_ = -1;
};

}  // namespace skyprobe
