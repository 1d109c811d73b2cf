// Reads the floating-point CFA DNG that HDRMerge writes (DNG 1.4: tiled, Deflate, floating-point
// predictor 34894, 16/24/32-bit floats), which neither dcraw nor Debian's LibRaw (built without
// zlib) can decode, so its merge can be scored like ours.
#pragma once

#include <filesystem>
#include <vector>

#include "skyprobe/capture/camera.hpp"

namespace skyprobe::bench {

struct FloatMosaic {
    int width_px = 0;
    int height_px = 0;
    CfaPattern cfa;
    double black_level = 0.0;
    double white_level = 0.0;
    std::vector<float> value;  // row-major raw values as stored (black not subtracted)
};

// Throws std::runtime_error naming the file and what is unsupported.
FloatMosaic read_float_dng(const std::filesystem::path& path);

}  // namespace skyprobe::bench
