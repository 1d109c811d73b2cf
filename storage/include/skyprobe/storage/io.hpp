// The archive's seams to the file system, so tests can fill the disk or fail a write on demand
// without root, loop mounts or tmpfs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "skyprobe/base/atomic_file.hpp"  // kTempMarker, shared with every writer
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

// Every file the archive writes goes through this. Implementations must be atomic: on failure
// no file exists at `path` and no temporary file is left (or only ones whose name contains
// kTempMarker, which start-up recovery removes). Errors: std::system_error with the errno
// (ENOSPC/EDQUOT/EFBIG for a full disk), or ProbeFileError from the EXR writer.
class StorageIo {
public:
    virtual ~StorageIo() = default;
    virtual void write_exr(const Probe& probe, const std::filesystem::path& path) = 0;
    // Temporary file beside `path`, write, fsync, rename, fsync the directory.
    virtual void write_file_atomic(const std::filesystem::path& path, const std::vector<unsigned char>& bytes) = 0;
    virtual void remove_file(const std::filesystem::path& path) = 0;  // missing is not an error
    // Renames a complete, durable file over `to` and fsyncs the directory (rewrite_probe_exr).
    // Throws std::system_error naming both.
    virtual void replace_file(const std::filesystem::path& from, const std::filesystem::path& to);
};

// The real thing: write_probe_exr (float32, ZIP) and write_file_atomically.
std::shared_ptr<StorageIo> make_posix_storage_io();

class FreeSpaceProbe {
public:
    virtual ~FreeSpaceProbe() = default;
    // Bytes available to this (unprivileged) process on the file system holding `dir`.
    virtual std::uint64_t free_bytes(const std::filesystem::path& dir) = 0;
};
// statvfs: f_bavail * f_frsize. Throws std::system_error naming the directory.
std::shared_ptr<FreeSpaceProbe> make_statvfs_free_space_probe();

// Lowercase hex SHA-256 (OpenSSL libcrypto) of a file, read in chunks. Throws StorageError naming it.
std::string sha256_file_hex(const std::filesystem::path& path);
std::string sha256_hex(const void* data, std::size_t size);

}  // namespace skyprobe
