// Synthetic probes and fault-injecting seams for the archive tests.
#pragma once

#include <cerrno>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <system_error>

#include "skyprobe/storage/archive.hpp"
#include "storage/storage_test_util.hpp"

namespace skyprobe::test {

// A small probe: a sky gradient with a bright sun inside the image circle, zero outside.
inline Probe make_probe(UtcTime start, int width_px = 64, int height_px = 48, int frames = 3) {
    Probe p;
    p.width_px = width_px;
    p.height_px = height_px;
    p.rgb_cd_m2.resize(static_cast<std::size_t>(width_px * height_px * 3));
    p.validity.resize(static_cast<std::size_t>(width_px * height_px));
    p.fisheye = {width_px / 2.0, height_px / 2.0, height_px / 2.0, 0.0};
    for (int y = 0; y < height_px; ++y)
        for (int x = 0; x < width_px; ++x) {
            const std::size_t i = static_cast<std::size_t>(y * width_px + x);
            const double dx = x + 0.5 - p.fisheye.center_x_px, dy = y + 0.5 - p.fisheye.center_y_px;
            const double r = std::sqrt(dx * dx + dy * dy) / p.fisheye.radius_px;
            if (r > 1.0) {
                p.validity[i] = static_cast<std::uint8_t>(Validity::outside_image);
                continue;
            }
            const bool sun = std::abs(dx - 5) < 1.5 && std::abs(dy + 4) < 1.5;
            const float sky = static_cast<float>(3000.0 + 4000.0 * r);
            const float v = sun ? 1.6e9f : sky;
            p.rgb_cd_m2[i * 3] = v * 0.9f;
            p.rgb_cd_m2[i * 3 + 1] = v;
            p.rgb_cd_m2[i * 3 + 2] = v * 1.2f;
            p.validity[i] = static_cast<std::uint8_t>(sun ? Validity::saturated_all : Validity::valid);
        }
    ProbeMetadata& m = p.metadata;
    m.capture_start = start;
    m.capture_end = start + std::chrono::seconds(45);
    m.site = {47.37, 8.54, 408.0};
    m.strategy = "predictive";
    m.calibration_id = "sim-true-1";
    m.camera = {"sim", "skyprobe", "Simulated DSLR", "SIM0001", true};
    m.sun = {150.0, 25.0, 25.03, 0.984};
    m.flags = {"sun_clipped"};
    m.motion_dropped_samples = 3;
    m.software_version = "test";
    for (int i = 0; i < frames; ++i) {
        FrameRecord f;
        f.settings = {i == 0 ? 4.0 : 16.0, 1.0 / std::pow(8.0, i), 100};
        f.exposure_start = start + std::chrono::seconds(10 * i);
        f.exposure_end = f.exposure_start + std::chrono::milliseconds(500);
        f.saturated_sky_fraction = 0.1 / (i + 1);
        f.underexposed_sky_fraction = 0.01 * i;
        f.reason = i == 0 ? "meter" : "saturated";
        m.frames.push_back(f);
    }
    return p;
}

inline RawFrame make_raw(int index, int width_px = 32, int height_px = 24) {
    RawFrame r;
    r.width_px = width_px;
    r.height_px = height_px;
    r.cfa_dn.assign(static_cast<std::size_t>(width_px * height_px), static_cast<std::uint16_t>(1000 + index));
    r.settings = {4.0, 1.0 / (1 << index), 100};
    r.exposure_start = utc("2026-12-13T10:15:00Z");
    r.exposure_end = r.exposure_start + std::chrono::milliseconds(100);
    r.camera = {"sim", "skyprobe", "Simulated DSLR", "SIM0001", true};
    return r;
}

// Delegates to the real file system, failing chosen writes with ENOSPC: before anything is
// written, or after leaving a partial temporary file (as a writer killed by a full disk would).
class FaultyIo final : public StorageIo {
public:
    enum class Target { none, exr, jpeg, raw };
    Target fail = Target::none;
    bool leave_partial_temp = true;

    void write_exr(const Probe& probe, const std::filesystem::path& path) override {
        if (fail == Target::exr) enospc(path);
        real_->write_exr(probe, path);
    }
    void write_file_atomic(const std::filesystem::path& path, const std::vector<unsigned char>& bytes) override {
        const bool is_raw = path.extension() == ".dng";
        if ((fail == Target::jpeg && !is_raw) || (fail == Target::raw && is_raw)) enospc(path);
        real_->write_file_atomic(path, bytes);
    }
    void remove_file(const std::filesystem::path& path) override { real_->remove_file(path); }

private:
    void enospc(const std::filesystem::path& path) {
        if (leave_partial_temp) std::ofstream(path.parent_path() / ("." + path.filename().string() + ".tmp.injected")) << "partial";
        throw std::system_error(ENOSPC, std::generic_category(), "writing " + path.string());
    }
    std::shared_ptr<StorageIo> real_ = make_posix_storage_io();
};

// A disk of `capacity_bytes` holding only the archive's files: free space is what they leave, so
// deleting files really frees space. The catalog's own files are not counted: their WAL grows by
// a few pages per transaction, which would make the byte arithmetic of the tests fragile.
class SimulatedDisk final : public FreeSpaceProbe {
public:
    std::uint64_t capacity_bytes = 1ULL << 40;
    std::uint64_t free_bytes(const std::filesystem::path& dir) override {
        std::uint64_t used = 0;
        for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
            if (e.is_regular_file() && e.path().filename().string().rfind(kCatalogFileName, 0) != 0)
                used += e.file_size();
        return used >= capacity_bytes ? 0 : capacity_bytes - used;
    }
    std::uint64_t used_bytes(const std::filesystem::path& dir) { return capacity_bytes - free_bytes(dir); }
};

inline std::vector<std::filesystem::path> files_under(const std::filesystem::path& dir) {
    std::vector<std::filesystem::path> out;
    if (!std::filesystem::exists(dir)) return out;
    for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
        if (e.is_regular_file()) out.push_back(e.path());
    return out;
}

}  // namespace skyprobe::test
