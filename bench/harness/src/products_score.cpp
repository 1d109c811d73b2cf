#include "skyprobe/bench/products_score.hpp"

#include <stdexcept>
#include <string>

namespace skyprobe::bench {
namespace {

std::optional<double> relative_error(const MeasuredValue& probe, const MeasuredValue& truth, bool& lower_bound) {
    if (!probe.value || !truth.value || *truth.value == 0.0) return std::nullopt;
    lower_bound = lower_bound || probe.lower_bound;
    return (*probe.value - *truth.value) / *truth.value;
}

}  // namespace

Probe truth_as_probe(const TruthImage& truth, const TruthCloudMask& cloud_mask, const Calibration& sensor_calibration,
                     const ProbeMetadata& metadata) {
    if (cloud_mask.width_px != truth.width_px || cloud_mask.height_px != truth.height_px)
        throw std::invalid_argument("the truth's cloud mask is " + std::to_string(cloud_mask.width_px) + "x" +
                                    std::to_string(cloud_mask.height_px) + ", its image " +
                                    std::to_string(truth.width_px) + "x" + std::to_string(truth.height_px));
    Probe p;
    p.width_px = truth.width_px;
    p.height_px = truth.height_px;
    p.rgb_cd_m2 = truth.rgb;
    p.fisheye = sensor_calibration.fisheye;
    p.luminance_weights = sensor_calibration.luminance_weights;
    p.metadata = metadata;
    p.validity.assign(cloud_mask.cloud.size(), static_cast<std::uint8_t>(Validity::outside_image));
    for (std::size_t i = 0; i < p.validity.size(); ++i)
        if (cloud_mask.cloud[i] != kTruthCloudNotSky) p.validity[i] = static_cast<std::uint8_t>(Validity::valid);
    return p;
}

std::optional<double> truth_cloud_fraction(const TruthCloudMask& cloud_mask, const ProbeGeometry& truth_geometry) {
    double sky_sr = 0.0;
    double cloud_sr = 0.0;
    for (std::size_t k = 0; k < truth_geometry.size(); ++k) {
        const std::uint8_t c = cloud_mask.cloud[truth_geometry.pixel_index(k)];
        if (c == kTruthCloudNotSky) continue;
        sky_sr += truth_geometry.solid_angle_sr(k);
        if (c != 0) cloud_sr += truth_geometry.solid_angle_sr(k);
    }
    if (sky_sr <= 0.0) return std::nullopt;
    return cloud_sr / sky_sr;
}

ProductsMetrics score_products(const SkyProducts& probe, const SkyProducts& truth, const SkyDirection& scene_sun,
                               std::optional<double> truth_cloud_fraction) {
    ProductsMetrics m;
    const IlluminanceProducts& p = probe.illuminance;
    const IlluminanceProducts& t = truth.illuminance;
    m.ghi_err = relative_error(p.ghi_lx, t.ghi_lx, m.lower_bound);
    m.dhi_err = relative_error(p.dhi_lx, t.dhi_lx, m.lower_bound);
    m.dni_err = relative_error(p.dni_lx, t.dni_lx, m.lower_bound);
    m.vertical_n_err = relative_error(p.vertical_lx.N, t.vertical_lx.N, m.lower_bound);
    m.vertical_e_err = relative_error(p.vertical_lx.E, t.vertical_lx.E, m.lower_bound);
    m.vertical_s_err = relative_error(p.vertical_lx.S, t.vertical_lx.S, m.lower_bound);
    m.vertical_w_err = relative_error(p.vertical_lx.W, t.vertical_lx.W, m.lower_bound);
    if (probe.sun.azimuth_deg.value && probe.sun.elevation_deg.value)
        m.sun_direction_err_deg =
            angular_distance_deg({*probe.sun.azimuth_deg.value, *probe.sun.elevation_deg.value}, scene_sun);
    if (probe.clouds.fraction.value && truth_cloud_fraction)
        m.cloud_fraction_err = *probe.clouds.fraction.value - *truth_cloud_fraction;
    return m;
}

}  // namespace skyprobe::bench
