// Scoring a probe's sky products (skyprobe/products) against the same products of the simulator's
// truth of the scene: the truth rendered in the sensor's geometry, made a probe whose every sky pixel
// is a valid sample, and given to the same computation. Shared by `skyprobe bench` and the products'
// accuracy tests, so both measure the products alike.
#pragma once

#include <optional>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"

namespace skyprobe::bench {

// The truth as a probe at the sensor's size: `truth`'s radiance, the calibration's fisheye and
// luminance weights, `metadata` (the probe's: its site and sun), and valid exactly where the truth's
// cloud mask has sky (outside_image elsewhere).
Probe truth_as_probe(const TruthImage& truth, const TruthCloudMask& cloud_mask, const Calibration& sensor_calibration,
                     const ProbeMetadata& metadata);

// The truth mask's cloud fraction: the solid angle of its cloud pixels over that of its sky pixels,
// with the geometry of truth_as_probe's probe. Empty when the mask has no sky pixel.
std::optional<double> truth_cloud_fraction(const TruthCloudMask& cloud_mask, const ProbeGeometry& truth_geometry);

// Each figure empty when the probe's or the truth's has no value (the sun down, no disc to measure).
struct ProductsMetrics {
    // (probe − truth) / truth, signed, of the products' illuminance figures (lux).
    std::optional<double> ghi_err;
    std::optional<double> dhi_err;
    std::optional<double> dni_err;  // the pyrheliometer's cone
    std::optional<double> vertical_n_err;
    std::optional<double> vertical_e_err;
    std::optional<double> vertical_s_err;
    std::optional<double> vertical_w_err;
    // The angle between the measured sun light's direction and where the scene put the sun.
    std::optional<double> sun_direction_err_deg;
    // The probe's cloud fraction minus the truth mask's (a difference of fractions, signed).
    std::optional<double> cloud_fraction_err;
    bool lower_bound = false;  // one of the probe's scored figures is a lower bound
};

ProductsMetrics score_products(const SkyProducts& probe, const SkyProducts& truth, const SkyDirection& scene_sun,
                               std::optional<double> truth_cloud_fraction);

}  // namespace skyprobe::bench
