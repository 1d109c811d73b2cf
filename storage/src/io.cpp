#include "skyprobe/storage/io.hpp"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <fstream>
#include <system_error>

#include <openssl/evp.h>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe {

namespace {

[[noreturn]] void throw_errno(int err, const std::string& what) {
    throw std::system_error(err, std::generic_category(), what);
}

// Owns a file descriptor; closing errors on the happy path are checked explicitly.
class Fd {
public:
    explicit Fd(int fd) : fd_(fd) {}
    ~Fd() {
        if (fd_ >= 0) ::close(fd_);
    }
    Fd(const Fd&) = delete;
    Fd& operator=(const Fd&) = delete;
    int get() const { return fd_; }
    int release() {
        const int fd = fd_;
        fd_ = -1;
        return fd;
    }

private:
    int fd_;
};

class PosixStorageIo final : public StorageIo {
public:
    void write_exr(const Probe& probe, const std::filesystem::path& path) override {
        write_probe_exr(probe, path, ExrPixelType::float32, false);
    }

    void write_file_atomic(const std::filesystem::path& path, const std::vector<unsigned char>& bytes) override {
        write_file_atomically(path, bytes);
    }

    void remove_file(const std::filesystem::path& path) override {
        if (::unlink(path.c_str()) != 0 && errno != ENOENT) throw_errno(errno, "removing " + path.string());
    }
};

}  // namespace

void StorageIo::replace_file(const std::filesystem::path& from, const std::filesystem::path& to) {
    if (::rename(from.c_str(), to.c_str()) != 0)
        throw_errno(errno, "renaming " + from.string() + " over " + to.string());
    fsync_directory(to.parent_path());
}

namespace {

class StatvfsFreeSpaceProbe final : public FreeSpaceProbe {
public:
    std::uint64_t free_bytes(const std::filesystem::path& dir) override {
        struct statvfs s {};
        if (::statvfs(dir.c_str(), &s) != 0) throw_errno(errno, "statvfs of " + dir.string());
        return static_cast<std::uint64_t>(s.f_bavail) * static_cast<std::uint64_t>(s.f_frsize);
    }
};

struct DigestContext {
    DigestContext() : ctx(EVP_MD_CTX_new()) {
        if (ctx == nullptr || EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr) != 1)
            throw StorageError("SHA-256: cannot initialise OpenSSL digest");
    }
    ~DigestContext() { EVP_MD_CTX_free(ctx); }
    DigestContext(const DigestContext&) = delete;
    DigestContext& operator=(const DigestContext&) = delete;
    void update(const void* data, std::size_t size) {
        if (EVP_DigestUpdate(ctx, data, size) != 1) throw StorageError("SHA-256: digest update failed");
    }
    std::string hex() {
        unsigned char digest[EVP_MAX_MD_SIZE];
        unsigned int length = 0;
        if (EVP_DigestFinal_ex(ctx, digest, &length) != 1) throw StorageError("SHA-256: digest final failed");
        static constexpr char kHex[] = "0123456789abcdef";
        std::string out;
        out.reserve(length * 2);
        for (unsigned int i = 0; i < length; ++i) {
            out += kHex[digest[i] >> 4];
            out += kHex[digest[i] & 15];
        }
        return out;
    }
    EVP_MD_CTX* ctx;
};

}  // namespace

std::shared_ptr<StorageIo> make_posix_storage_io() { return std::make_shared<PosixStorageIo>(); }

std::shared_ptr<FreeSpaceProbe> make_statvfs_free_space_probe() { return std::make_shared<StatvfsFreeSpaceProbe>(); }

std::string sha256_hex(const void* data, std::size_t size) {
    DigestContext d;
    d.update(data, size);
    return d.hex();
}

std::string sha256_file_hex(const std::filesystem::path& path) {
    Fd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
    if (fd.get() < 0) throw StorageError("SHA-256 of " + path.string() + ": " + std::generic_category().message(errno));
    DigestContext d;
    std::vector<unsigned char> buffer(1 << 20);
    for (;;) {
        const ssize_t n = ::read(fd.get(), buffer.data(), buffer.size());
        if (n < 0) {
            if (errno == EINTR) continue;
            throw StorageError("SHA-256 of " + path.string() + ": " + std::generic_category().message(errno));
        }
        if (n == 0) break;
        d.update(buffer.data(), static_cast<std::size_t>(n));
    }
    return d.hex();
}

}  // namespace skyprobe
