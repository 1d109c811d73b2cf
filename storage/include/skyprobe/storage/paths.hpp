// Where archive files live, relative to the data directory, by the UTC date of capture start:
//   probes/2026/12/13/20261213T101500Z.exr   (+ .jpg beside it)
//   raws/2026/12/13/20261213T101500Z-f0.dng  (frame index after -f, only when raws are kept)
// Two probes starting in the same second get a "-1", "-2", ... suffix before the extension.
#pragma once

#include <filesystem>
#include <string>

#include "skyprobe/base/clock.hpp"

namespace skyprobe {

inline constexpr const char* kCatalogFileName = "catalog.sqlite3";

std::string probe_relative_stem(UtcTime capture_start, int duplicate = 0);  // "probes/2026/12/13/20261213T101500Z"
std::string probe_exr_relative_path(UtcTime capture_start, int duplicate = 0);
std::string preview_relative_path(const std::string& exr_relative_path);  // ".exr" -> ".jpg"
std::string raw_relative_path(UtcTime capture_start, int frame_index, int duplicate = 0);
// The raw beside a given probe: "probes/.../X.exr" -> "raws/.../X-f<i>.dng".
std::string raw_relative_path_for(const std::string& exr_relative_path, int frame_index);

// A relative archive path a client may ask for: no absolute paths, no "..", no empty or dot
// segments, only [A-Za-z0-9._-] per segment. Used before touching the file system.
bool is_safe_relative_path(const std::string& relative_path);

// Opens root/relative_path read-only, refusing to resolve outside `root`: a symlink anywhere on
// the way (a day directory, the file) that leads out of the data directory, or an absolute
// one, fails with errno EXDEV or ELOOP. Returns the descriptor, or -1 with errno set.
int open_beneath(const std::filesystem::path& root, const std::string& relative_path);

// Whether `path` (existing or not) resolves inside `root` once every symlink on the way is
// followed: its nearest existing ancestor, made canonical, lies under root's canonical path. The
// archive checks this before it creates, writes, reads or deletes a file, so a day directory
// that is a symlink out of the data directory is never followed.
bool resolves_beneath(const std::filesystem::path& root, const std::filesystem::path& path);

}  // namespace skyprobe
