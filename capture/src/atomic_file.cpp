#include "atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

namespace skyprobe::detail {

namespace {

[[noreturn]] void fail(const std::filesystem::path& path, const char* step, int error) {
    throw std::runtime_error("cannot write '" + path.string() + "': " + step + ": " + std::strerror(error));
}

void write_all(int fd, std::span<const unsigned char> bytes, const std::filesystem::path& temp) {
    std::size_t written = 0;
    while (written < bytes.size()) {
        const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
        if (n < 0) {
            if (errno == EINTR) {
                continue;
            }
            fail(temp, "write", errno);
        }
        written += static_cast<std::size_t>(n);
    }
}

}  // namespace

void write_file_atomically(const std::filesystem::path& path, std::span<const unsigned char> bytes) {
    if (path.filename().empty()) {
        throw std::runtime_error("cannot write '" + path.string() + "': not a file name");
    }
    // mkostemp gives a unique name, so concurrent writers of the same target never share a temp file.
    std::string temp_template = (path.parent_path() / ("." + path.filename().string() + ".tmp.XXXXXX")).string();
    const int fd = ::mkostemp(temp_template.data(), O_CLOEXEC);
    if (fd < 0) {
        fail(path, "create temporary file", errno);
    }
    const std::filesystem::path temp = temp_template;
    // mkostemp creates 0600; a calibration or raw file is ordinary data others may read.
    ::fchmod(fd, 0644);
    try {
        write_all(fd, bytes, temp);
        if (::fsync(fd) != 0) {
            fail(path, "fsync", errno);
        }
    } catch (...) {
        ::close(fd);
        ::unlink(temp.c_str());
        throw;
    }
    if (::close(fd) != 0) {
        const int error = errno;
        ::unlink(temp.c_str());
        fail(path, "close", error);
    }
    if (::rename(temp.c_str(), path.c_str()) != 0) {
        const int error = errno;
        ::unlink(temp.c_str());
        fail(path, "rename", error);
    }
    // The rename is only durable once the directory entry is on disk.
    const auto directory = path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path();
    const int dir_fd = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir_fd >= 0) {
        ::fsync(dir_fd);
        ::close(dir_fd);
    }
}

}  // namespace skyprobe::detail
