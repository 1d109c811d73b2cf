// Raw files: DNG written with libtiff (CFA tags, exposure EXIF), and any raw (our DNGs, real
// cameras' CR2/NEF) read through LibRaw without demosaicing, scaling or white balance.
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "skyprobe/capture/camera.hpp"

namespace skyprobe {

class RawFileError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// Writes atomically (temporary file, fsync, rename). Throws RawFileError naming the path.
void write_dng(const RawFrame& frame, const std::filesystem::path& path);
std::vector<unsigned char> encode_dng(const RawFrame& frame);

// Throws RawFileError naming the file: unreadable, not a raw, no CFA, or missing exposure tags.
RawFrame read_raw(const std::filesystem::path& path);

// A raw file's geometry, CFA and exposure from its tags alone: LibRaw opens it without decoding
// its pixels, so checking a set of files costs a fraction of reading them. Throws the same
// RawFileError as read_raw for everything that needs no pixels (read_raw may still fail later on
// corrupt pixel data or black/white levels).
struct RawFileInfo {
    int width_px = 0;
    int height_px = 0;
    CfaPattern cfa;
    ExposureSettings settings;
    UtcTime exposure_start{};
    UtcTime exposure_end{};
    CameraIdentity camera;
};
RawFileInfo read_raw_info(const std::filesystem::path& path);
RawFrame decode_raw(const std::vector<unsigned char>& bytes, const std::string& name_for_errors);

}  // namespace skyprobe
