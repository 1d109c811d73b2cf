// Per-pixel tables of one probe geometry (frame size, fisheye, calibration): the sky pixels' indices,
// unit directions (x east, y north, z up; z is the horizontal plane's cosine) and solid angles. Built
// once per calibration and probe size and shared by every probe of that geometry, so a probe's
// products cost a pass over its pixels, not a trigonometric evaluation per pixel.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

class ProbeGeometry {
public:
    // Throws std::invalid_argument when the sizes or the fisheye radius are not positive.
    ProbeGeometry(const Calibration& calibration, int width_px, int height_px, const FisheyeGeometry& probe_fisheye);
    // The geometry of this probe's frame under this calibration.
    static ProbeGeometry of(const Probe& probe, const Calibration& calibration);
    // Without the rig's calibration: the probe's own fisheye and no horizon mask (the probe's validity
    // already marks what lay below it). Pixel solid angles depend only on the fisheye, so the
    // integrals are the same.
    static ProbeGeometry of(const Probe& probe);

    // True when `probe` has this geometry's size and fisheye (the tables apply to it).
    bool matches(const Probe& probe) const;
    // Throws std::invalid_argument naming `what` when it does not.
    void require_match(const Probe& probe, const char* what) const;

    int width_px() const { return width_px_; }
    int height_px() const { return height_px_; }
    const FisheyeGeometry& fisheye() const { return fisheye_; }
    const Calibration& calibration() const { return calibration_; }

    // The pixels inside the image circle and above the calibration's horizon mask, row-major.
    std::size_t size() const { return pixel_.size(); }
    std::size_t pixel_index(std::size_t k) const { return pixel_[k]; }  // y * width + x
    const float* direction(std::size_t k) const { return &direction_[3 * k]; }
    double solid_angle_sr(std::size_t k) const { return solid_angle_sr_[k]; }
    const std::vector<double>& solid_angle_table_sr() const { return solid_angle_sr_; }
    // The sky pixels as runs of consecutive pixels of one row: table entries [k_begin, k_begin + length)
    // are probe pixels y * width + x_begin onward. Passes walk them without an index per pixel.
    struct Run {
        std::uint32_t k_begin;
        std::uint32_t y;
        std::uint32_t x_begin;
        std::uint32_t length;
    };
    const std::vector<Run>& runs() const { return runs_; }
    // The table index of probe pixel y * width + x, or kNotSky.
    static constexpr std::uint32_t kNotSky = 0xFFFFFFFFu;
    std::uint32_t index_of_pixel(std::size_t pixel) const { return index_of_pixel_[pixel]; }

private:
    Calibration calibration_;
    int width_px_ = 0;
    int height_px_ = 0;
    FisheyeGeometry fisheye_;
    std::vector<std::uint32_t> pixel_;
    std::vector<float> direction_;  // 3 per pixel
    std::vector<double> solid_angle_sr_;
    std::vector<std::uint32_t> index_of_pixel_;
    std::vector<Run> runs_;
};

// Keeps the last geometry built and rebuilds it only when a probe's size, fisheye or calibration
// differs, so a stream of probes from one rig builds the tables once. Not thread-safe: one per thread.
class ProbeGeometryCache {
public:
    const ProbeGeometry& get(const Probe& probe, const Calibration& calibration);

private:
    std::unique_ptr<ProbeGeometry> geometry_;
    std::string calibration_key_;
};

}  // namespace skyprobe
