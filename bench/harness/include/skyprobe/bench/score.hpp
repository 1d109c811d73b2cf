// `skyprobe bench --score`: one file (ours or a peer tool's output) scored against a scene's truth
// with the same metrics as the in-process bench.
#pragma once

#include <filesystem>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/bench/metrics.hpp"

namespace skyprobe::bench {

// Reads a linear RGB OpenEXR image (what the truth, our probe and pfstools' pfsout write; HDRMerge's
// float DNG has its own reader). Its fisheye geometry is the calibration's scaled to the image's
// width (a half-size probe or a full-size render).
// Throws std::runtime_error naming the file.
LinearImage read_linear_image(const std::filesystem::path& path, const Calibration& sensor_calibration);
void write_linear_image_exr(const LinearImage& image, const std::filesystem::path& path);

// The sensor calibration's geometry for an image `width_px` wide (same aspect).
FisheyeGeometry scaled_geometry(const Calibration& sensor_calibration, int width_px);

struct ScoreFileOptions {
    // A tool that knows nothing of the lens's vignetting: divide its output by the calibration's
    // vignetting at this f-number (0 = the file is already calibrated, e.g. our probe).
    double flat_field_f_number = 0.0;
    bool fit_global_scale = false;  // for tools that output relative units
};

// Scores `file` against `truth` (a linear cd/m² render at sensor size), on the grid of the
// half-size probe geometry (our probe: on its own grid), with the sun where the bench's scene.json
// says. The sun's energy is scored against `sampled_truth` (truth_sampled.exr from `bench
// --frames-out`: the truth sampled on the CFA and developed like a probe, on the scoring grid), as
// the in-process bench does, so every tool's sun_energy_err is the merge's and sun_sampling_err the
// Bayer sampling's. Throws std::runtime_error naming a file that cannot be read or whose size is not
// the scoring grid's.
SkyMetrics score_file(const std::filesystem::path& file, const std::filesystem::path& truth,
                      const std::filesystem::path& sampled_truth, const Calibration& sensor_calibration,
                      const SkyDirection& sun, const ScoreFileOptions& options);

// Where `bench --frames-out` puts the sampled truth: truth_sampled.exr next to `truth`.
std::filesystem::path sampled_truth_next_to(const std::filesystem::path& truth);

}  // namespace skyprobe::bench
