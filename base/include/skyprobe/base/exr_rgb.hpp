// Plain float RGB images in OpenEXR files: the simulator's truth and environment maps, and the
// bench's reading of other tools' output. Straight OpenEXR, so a program that only needs this does
// not load OpenImageIO (hundreds of shared libraries on Debian) at start-up.
#pragma once

#include <filesystem>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace skyprobe {

// Interleaved float32 R G B, row-major, top row first.
struct ExrRgbImage {
    int width_px = 0;
    int height_px = 0;
    std::vector<float> rgb;
};

// True if the file starts with OpenEXR's magic number (false for a missing or unreadable file).
bool is_openexr_file(const std::filesystem::path& path);

// The channel names in the file's header, without reading any pixels. Throws std::runtime_error
// naming the file when it is not a readable OpenEXR file.
std::vector<std::string> exr_channel_names(const std::filesystem::path& path);

// Reads the R, G and B channels as float32 (half and uint channels are converted). A file with only
// a luminance channel (Y) or a single channel of any name is read as grey (the same value in R, G
// and B). Throws std::runtime_error naming the file and, for a file without usable channels, the
// channels it has.
ExrRgbImage read_exr_rgb(const std::filesystem::path& path);

// What the standard envmap attribute says the image is: nothing, or an equirectangular environment
// map (OpenEXR's latlong convention, ImfEnvmap.h).
enum class ExrEnvmap { none, latlong };

// Writes float32 R, G, B, ZIP compressed, with optional string attributes in the header. Not
// atomic: wrap in replace_file_atomically (atomic_file.hpp) when a reader may see the path.
// Throws std::invalid_argument when rgb.size() != width_px * height_px * 3, std::runtime_error
// naming the file when writing fails.
void write_exr_rgb(const std::filesystem::path& path, int width_px, int height_px, std::span<const float> rgb,
                   const std::vector<std::pair<std::string, std::string>>& string_attributes = {},
                   ExrEnvmap envmap = ExrEnvmap::none);

}  // namespace skyprobe
