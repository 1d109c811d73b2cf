// Crash-safe file replacement: the one way every skyprobe writer (calibration, raw frames, probe
// EXRs, previews, the simulator's truth, bench reports) puts a file in place.
#pragma once

#include <filesystem>
#include <functional>
#include <span>

namespace skyprobe {

// Temporary files carry this in their name (".<target>.tmp.XXXXXX<ext>"), so start-up recovery
// can recognise and remove the leftovers of a writer killed mid-write.
inline constexpr const char* kTempMarker = ".tmp";

// Writes `bytes` to a temporary file beside `path`, fsyncs it, renames it over `path` and fsyncs
// the directory, so a reader (or a reboot) sees either the old file or the complete new one.
// On failure no temporary file is left. Throws std::system_error carrying the errno (ENOSPC for a
// full disk) with a message naming the path and the failing step.
void write_file_atomically(const std::filesystem::path& path, std::span<const unsigned char> bytes);

// The same for writers that insist on opening a path themselves (OpenEXR, OpenImageIO):
// `write_temporary` is given a fresh temporary path beside `path`, with the target's extension
// kept so format-by-extension writers pick the right format. Exceptions it throws propagate
// unchanged after the temporary file is removed.
void replace_file_atomically(const std::filesystem::path& path,
                             const std::function<void(const std::filesystem::path& temporary)>& write_temporary);

// Makes a directory entry (a rename, a new file) durable. Throws std::system_error naming it.
void fsync_directory(const std::filesystem::path& directory);

}  // namespace skyprobe
