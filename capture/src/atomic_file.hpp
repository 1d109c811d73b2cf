// Crash-safe file replacement shared by the calibration and raw-file writers.
#pragma once

#include <filesystem>
#include <span>

namespace skyprobe::detail {

// Writes `bytes` to a temporary file next to `path`, fsyncs it, renames it over `path` and
// fsyncs the directory, so a reader sees either the old file or the complete new one.
// Throws std::runtime_error naming the path and the failing step.
void write_file_atomically(const std::filesystem::path& path, std::span<const unsigned char> bytes);

}  // namespace skyprobe::detail
