#include "skyprobe/hdr/sky_measure.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace skyprobe {

namespace {

// The zenith cone's radius in probe pixels (equidistant fisheye: radius_px spans 90°).
double zenith_radius_px(const FisheyeGeometry& g) { return std::max(1.0, g.radius_px * kZenithConeDeg / 90.0); }

}  // namespace

SkyMeasure measure_sky(const Probe& probe) {
    SkyMeasure m;
    const std::size_t n = static_cast<std::size_t>(probe.width_px) * static_cast<std::size_t>(probe.height_px);
    if (probe.validity.size() < n || probe.rgb_cd_m2.size() < 3 * n) return m;
    const double r_px = zenith_radius_px(probe.fisheye);
    double zenith_sum_cd_m2 = 0.0;
    std::uint64_t zenith_pixels = 0;
    for (int y = 0; y < probe.height_px; ++y) {
        for (int x = 0; x < probe.width_px; ++x) {
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(probe.width_px) + static_cast<std::size_t>(x);
            const auto v = static_cast<Validity>(probe.validity[i]);
            if (v == Validity::outside_image) continue;
            ++m.sky_pixels;
            if (v == Validity::valid) ++m.valid_pixels;
            if (v == Validity::underexposed_all) ++m.underexposed_pixels;
            if (v == Validity::saturated_all) ++m.saturated_pixels;
            const double dx = x + 0.5 - probe.fisheye.center_x_px;
            const double dy = y + 0.5 - probe.fisheye.center_y_px;
            if (dx * dx + dy * dy > r_px * r_px) continue;
            double l_cd_m2 = 0.0;
            for (int c = 0; c < 3; ++c) l_cd_m2 += probe.luminance_weights[c] * probe.rgb_cd_m2[3 * i + c];
            if (!std::isfinite(l_cd_m2)) continue;
            zenith_sum_cd_m2 += l_cd_m2;
            ++zenith_pixels;
        }
    }
    if (m.sky_pixels > 0) m.valid_sky_fraction = static_cast<double>(m.valid_pixels) / m.sky_pixels;
    if (zenith_pixels > 0) m.zenith_cd_m2 = std::max(0.0, zenith_sum_cd_m2 / zenith_pixels);
    return m;
}

std::string describe_unmeasurable_sky(const SkyMeasure& measure, double sun_elevation_deg) {
    // The minus sign is U+2212, as the status reads it; one decimal for the elevation, two
    // significant digits for a luminance below 10 cd/m² and whole cd/m² above.
    const double e = std::round(sun_elevation_deg * 10.0) / 10.0;
    char elevation[32];
    std::snprintf(elevation, sizeof elevation, "%s%.1f", e < 0.0 ? "\u2212" : "", std::fabs(e));
    char luminance[32];
    std::snprintf(luminance, sizeof luminance, measure.zenith_cd_m2 < 10.0 ? "%.2g" : "%.0f", measure.zenith_cd_m2);
    return std::string(measure.too_dark() ? "too dark" : "too bright") + " to measure (sun " + elevation +
           "\u00b0, sky " + luminance + " cd/m\u00b2 at the zenith)";
}

}  // namespace skyprobe
