// Scoring a probe against ground truth, shared by the in-process bench and `bench --score`
// (the peers' outputs), so every row of every table is measured the same way.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe::bench {

// A linear RGB image in a fisheye geometry (a truth render, a peer's output).
struct LinearImage {
    int width_px = 0;
    int height_px = 0;
    std::vector<float> rgb;  // interleaved RGB
    FisheyeGeometry fisheye;
};

struct SkyMetrics {
    // Over the sky pixels with a valid sample (validity == valid, finite), the sun's 5 degrees excluded:
    double sky_rel_rms = 0.0;  // RMS of (probe - truth) / truth
    double sky_rel_p99 = 0.0;  // 99th percentile of |probe - truth| / truth
    // The same RMS for the CFA-sampled truth over the same pixels: the floor a perfect merge reaches at
    // this size (the demosaic's colour aliasing at sharp cloud edges). The sky error itself stays
    // against the scene's truth, so tools with their own demosaic are scored alike. Empty: no sampled
    // truth, or no valid sky sample.
    std::optional<double> sky_sampling_rel_rms;
    // Integrals (hdr/integrals.hpp) over every scored sky pixel, flagged ones included:
    // |E_probe - E_sampled| / E_sampled over the disc + 5 deg, against the CFA-sampled truth
    // (developed_truth) when the score has one, else against the scene's truth: what the merge and the
    // strategy cost. Empty: no sun above the horizon.
    std::optional<double> sun_energy_err;
    // (E_sampled - E_truth) / E_truth, signed: what a disc this small costs on a Bayer sensor at this
    // size, common to every strategy and tool (negative: the sampled disc holds less than the scene's).
    // Empty: no sampled truth, or no sun.
    std::optional<double> sun_sampling_err;
    // |GHI_probe - GHI_ref| / GHI_ref, the reference being the CFA-sampled truth when the score has one
    // (the sun is a large part of GHI, and its disc's sampling with it), else the scene's truth.
    double ghi_err = 0.0;
    // (GHI_sampled - GHI_truth) / GHI_truth, signed, as sun_sampling_err. Empty: no sampled truth.
    std::optional<double> ghi_sampling_err;
    bool ghi_lower_bound = false;  // a pixel in it was saturated in every frame
    bool sun_energy_lower_bound = false;
    // Sky pixels without any valid sample (saturated or underexposed in every frame, or non-finite),
    // as a fraction of sky_pixels; they are counted here and left out of the sky error.
    double no_sample_fraction = 0.0;
    std::uint64_t sky_pixels = 0;           // scored sky pixels (wholly inside the circle, above the mask)
    std::uint64_t saturated_pixels = 0;     // of those, saturated_all
    std::uint64_t underexposed_pixels = 0;  // underexposed_all
    std::uint64_t non_finite_pixels = 0;    // NaN or Inf in the probe (integrated as zero)
    std::uint64_t scored_pixels = 0;        // pixels in sky_rel_rms / sky_rel_p99 (0: both undefined)
    // The flagged pixels' own error, apart: RMS of (probe - truth) / truth over the finite
    // no-sample pixels outside the sun's cone (a lower bound or the longest frame's noisy estimate).
    double no_sample_rel_rms = 0.0;
    std::uint64_t no_sample_scored_pixels = 0;  // 0: no_sample_rel_rms undefined
    bool sky_error_defined() const { return scored_pixels > 0; }
    double ghi_probe_lux = 0.0;
    double ghi_truth_lux = 0.0;
    double sun_energy_probe_lux = 0.0;    // hdr::sun_energy: the cone's illuminance at normal incidence
    double sun_energy_truth_lux = 0.0;    // the scene's full-RGB truth
    double sun_energy_sampled_lux = 0.0;  // the CFA-sampled truth (0 when the score has none)
    double ghi_sampled_lux = 0.0;         // the CFA-sampled truth's GHI (0 when the score has none)
    double scale_applied = 1.0;           // the global scale fitted for relative-unit inputs, 1 otherwise
};

struct ScoreOptions {
    double sun_exclusion_deg = 5.0;  // sky error ignores this cone around the sun
    double circumsolar_deg = 5.0;    // sun energy: the disc plus this much around it (hdr::sun_energy)
    bool fit_global_scale = false;   // for tools that output relative units
};

// Calibration whose pixel geometry is the probe's (a half-size probe has half the centre and
// radius), so direction_of_pixel, is_sky and pixel_solid_angle_sr apply to probe pixels.
Calibration calibration_for_geometry(const Calibration& calibration, const FisheyeGeometry& fisheye, int width_px,
                                     int height_px);

// Luminance of `image` brought to the probe's grid: each probe pixel is the mean over the image
// pixels whose centres fall in it (exact for a half-size probe of a full-size render). The two
// geometries must share the north azimuth (they come from one camera).
std::vector<double> luminance_on_grid(const LinearImage& image, const Rgb& luminance_weights,
                                      const FisheyeGeometry& grid, int grid_width_px, int grid_height_px);

// Scores a probe's luminance (and validity, when known; without it every finite pixel counts as
// sampled) against truth on the same grid, over the sky pixels wholly inside the image circle (and
// not flagged outside_image by the probe). GHI and sun energy are hdr/integrals.hpp's integrals
// of both images over those pixels. `sun` is where the sun was at the probe's reference time.
SkyMetrics score_luminance(const std::vector<double>& probe_cd_m2, const std::vector<std::uint8_t>* validity,
                           const std::vector<double>& truth_cd_m2, const Calibration& grid_calibration,
                           const SkyDirection& sun, const ScoreOptions& options = {});

// As above, with the integrals scored against `sampled_truth_cd_m2` (developed_truth's luminance on
// the same grid, composed like the truth): sun_energy_err and ghi_err are the probe against it,
// sun_sampling_err and ghi_sampling_err it against the scene's truth. The per-pixel sky error stays
// against the scene's truth (outside the sun's 5 deg the sampled truth differs from it only at sharp
// cloud edges, by far less than any probe's sky error).
SkyMetrics score_luminance(const std::vector<double>& probe_cd_m2, const std::vector<std::uint8_t>* validity,
                           const std::vector<double>& truth_cd_m2, const std::vector<double>& sampled_truth_cd_m2,
                           const Calibration& grid_calibration, const SkyDirection& sun,
                           const ScoreOptions& options = {});

// What a perfect merge would give: the truth (linear Rec.709 cd/m², interleaved RGB at the sensor
// calibration's size) turned into the camera's raw RGB behind the ND and sampled on `cfa` exactly as
// the sensor samples it (one colour per pixel), then developed by the production develop() in `mode`.
// Between a probe and this only the merge's (and the strategy's) error remains; what it differs from
// the truth by is the Bayer sampling and the demosaic, common to every merge -- a solar disc of a few
// pixels whose edge falls on a blue site loses several percent of its luminance in a plain demosaic.
// `metadata` is what develop() is given: with our probe's (its sun), the half-size develop resamples
// the disc as it does the probe's; without (the default), each block keeps its own sites, as a tool
// with a plain demosaic sees it. Throws std::invalid_argument when the truth is not 3 x width x height
// of the calibration.
Probe developed_truth(const std::vector<float>& truth_rgb_cd_m2, const Calibration& sensor_calibration,
                      const CfaPattern& cfa, DemosaicMode mode, const ProbeMetadata& metadata = {});

// Least-squares scale s minimising sum((s*p - t)/t)^2 over the sky pixels outside the sun's cone
// where both are positive and the probe has a valid sample (relative-error metric, so dim and
// bright pixels count alike).
double fit_relative_scale(const std::vector<double>& probe_cd_m2, const std::vector<std::uint8_t>* validity,
                          const std::vector<double>& truth_cd_m2, const Calibration& grid_calibration,
                          const SkyDirection& sun, double exclusion_deg);

std::vector<double> probe_luminance(const Probe& probe);

// The grid pixels whose centre direction lies within cone_deg of `sun` (1), the others 0.
std::vector<std::uint8_t> sun_cone_mask(const Calibration& grid_calibration, const SkyDirection& sun, double cone_deg);

// The truth for a probe with two motion references (probe.hpp: the sun's region as at
// sun_reference_time, the rest of the sky as at sky_reference_time): the pixels within cone_deg of
// `sun` (where the sun is at sun_reference_time) from sun_truth, the others from sky_truth, so each
// part is scored at the moment the probe shows it.
std::vector<double> compose_truth(const std::vector<double>& sky_truth_cd_m2,
                                  const std::vector<double>& sun_truth_cd_m2, const Calibration& grid_calibration,
                                  const SkyDirection& sun, double cone_deg);

}  // namespace skyprobe::bench
