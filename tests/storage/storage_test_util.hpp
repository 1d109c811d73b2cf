// Shared helpers of the storage tests: a temporary directory and synthetic catalog rows.
#pragma once

#include <stdlib.h>

#include <filesystem>
#include <string>

#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::test {

class TempDir {
public:
    TempDir() {
        std::string templ = (std::filesystem::temp_directory_path() / "skyprobe-storage-XXXXXX").string();
        path_ = ::mkdtemp(templ.data());
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(path_, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    const std::filesystem::path& path() const { return path_; }

private:
    std::filesystem::path path_;
};

inline UtcTime utc(const char* iso) { return parse_iso8601(iso); }

inline ProbeRow make_row(UtcTime start, const std::string& exr_path, int frames = 3) {
    ProbeRow r;
    r.capture_start = start;
    r.capture_end = start + std::chrono::seconds(50);
    r.site = {47.0, 8.0, 400.0};
    r.strategy = "predictive";
    r.calibration_id = "sim-true";
    r.camera_backend = "sim";
    r.camera_model = "Simulated DSLR";
    r.simulated = true;
    r.flags = {"sun_clipped"};
    r.frame_count = frames;
    r.exr_path = exr_path;
    r.jpeg_path = exr_path + ".jpg";
    r.exr_byte_size = 1000;
    r.jpeg_byte_size = 100;
    r.exr_sha256 = std::string(64, 'a');
    r.sun_azimuth_deg = 180.0;
    r.sun_elevation_deg = 30.0;
    r.motion_dropped_samples = 7;
    for (int i = 0; i < frames; ++i) {
        FrameRow f;
        f.index = i;
        f.settings = {4.0 * (i + 1), 1.0 / (1 << (3 * i)), 100};
        f.exposure_start = start + std::chrono::seconds(7 * i);
        f.exposure_end = f.exposure_start + std::chrono::seconds(1);
        f.saturated_sky_fraction = 0.01 * i;
        f.underexposed_sky_fraction = 0.02 * i;
        f.reason = i == 0 ? "meter" : "saturated";
        r.frames.push_back(f);
    }
    return r;
}

}  // namespace skyprobe::test
