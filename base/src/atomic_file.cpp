#include "skyprobe/base/atomic_file.hpp"

#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <string>
#include <system_error>
#include <utility>

namespace skyprobe {

namespace {

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& step, int error) {
    throw std::system_error(error, std::generic_category(), "cannot write '" + path.string() + "': " + step);
}

struct TemporaryFile {
    int fd = -1;
    std::filesystem::path path;
};

// A fresh name of six random letters per attempt (O_EXCL), so concurrent writers of the same
// target never share a file. open() with 0666 leaves the mode to the process umask (the unit's
// UMask=), where mkstemp would force 0600 and a fixed chmod would override what the admin chose.
TemporaryFile create_temporary_beside(const std::filesystem::path& path) {
    if (path.filename().empty() || path.filename() == "." || path.filename() == "..") {
        fail(path, "not a file name", EINVAL);
    }
    static constexpr char kLetters[] = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    const std::string extension = path.extension().string();
    constexpr int kAttempts = 100;
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
        unsigned char random[6];
        if (::getrandom(random, sizeof random, 0) != static_cast<ssize_t>(sizeof random)) {
            fail(path, "draw a temporary name", errno);
        }
        std::string suffix;
        for (const unsigned char r : random) suffix += kLetters[r % (sizeof kLetters - 1)];
        const std::string name =
            (path.parent_path() / ("." + path.filename().string() + kTempMarker + "." + suffix + extension)).string();
        const int fd = ::open(name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd >= 0) return {fd, name};
        if (errno != EEXIST) fail(path, "create temporary file", errno);
    }
    fail(path, "create temporary file (no free name)", EEXIST);
}

void write_all(int fd, std::span<const unsigned char> bytes, const std::filesystem::path& temporary) {
    std::size_t written = 0;
    while (written < bytes.size()) {
        const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
        if (n < 0) {
            if (errno == EINTR) {
                continue;
            }
            fail(temporary, "write", errno);
        }
        written += static_cast<std::size_t>(n);
    }
}

void sync_and_close(int fd, const std::filesystem::path& temporary) {
    if (::fsync(fd) != 0) {
        const int error = errno;
        ::close(fd);
        fail(temporary, "fsync", error);
    }
    if (::close(fd) != 0) {
        fail(temporary, "close", errno);
    }
}

void rename_into_place(const std::filesystem::path& temporary, const std::filesystem::path& path) {
    if (::rename(temporary.c_str(), path.c_str()) != 0) {
        fail(path, "rename from " + temporary.filename().string(), errno);
    }
    fsync_directory(path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path());
}

}  // namespace

void fsync_directory(const std::filesystem::path& directory) {
    const int fd = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) {
        throw std::system_error(errno, std::generic_category(),
                                "cannot open directory '" + directory.string() + "' to sync it");
    }
    const int rc = ::fsync(fd);
    const int error = errno;
    ::close(fd);
    // EINVAL: the file system cannot sync directories (some FUSE mounts); the rename stands.
    if (rc != 0 && error != EINVAL) {
        throw std::system_error(error, std::generic_category(), "cannot sync directory '" + directory.string() + "'");
    }
}

void write_file_atomically(const std::filesystem::path& path, std::span<const unsigned char> bytes) {
    TemporaryFile temporary = create_temporary_beside(path);
    try {
        write_all(temporary.fd, bytes, temporary.path);
        const int fd = std::exchange(temporary.fd, -1);
        sync_and_close(fd, temporary.path);
        rename_into_place(temporary.path, path);
    } catch (...) {
        if (temporary.fd >= 0) {
            ::close(temporary.fd);
        }
        ::unlink(temporary.path.c_str());
        throw;
    }
}

void replace_file_atomically(const std::filesystem::path& path,
                             const std::function<void(const std::filesystem::path& temporary)>& write_temporary) {
    TemporaryFile temporary = create_temporary_beside(path);
    ::close(temporary.fd);
    try {
        write_temporary(temporary.path);
        // Reopen by name: the writer may have replaced the inode mkostemps created.
        const int fd = ::open(temporary.path.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) {
            fail(temporary.path, "reopen to sync", errno);
        }
        sync_and_close(fd, temporary.path);
        rename_into_place(temporary.path, path);
    } catch (...) {
        ::unlink(temporary.path.c_str());
        throw;
    }
}

}  // namespace skyprobe
