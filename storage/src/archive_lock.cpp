#include "skyprobe/storage/archive_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <system_error>

#include "skyprobe/storage/catalog.hpp"  // StorageError

namespace skyprobe {

ArchiveLock::ArchiveLock(const std::filesystem::path& data_dir) {
    const std::filesystem::path lock_path = data_dir / kArchiveLockFileName;
    fd_ = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0)
        throw StorageError("archive: cannot open " + lock_path.string() + ": " +
                           std::generic_category().message(errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
        const int err = errno;
        ::close(fd_);
        fd_ = -1;
        throw StorageError("archive: " + data_dir.string() + " is in use by another process (" + lock_path.string() +
                           ": " + std::generic_category().message(err) + ")");
    }
}

ArchiveLock::~ArchiveLock() {
    if (fd_ >= 0) ::close(fd_);
}

}  // namespace skyprobe
