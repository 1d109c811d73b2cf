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
RawFrame decode_raw(const std::vector<unsigned char>& bytes, const std::string& name_for_errors);

}  // namespace skyprobe
