#include "sun_measure.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>

#include "skyprobe/products/sky_products.hpp"

namespace skyprobe::products_detail {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kSurroundInnerDeg = kDirectConeHalfAngleDeg;
constexpr double kSurroundOuterDeg = kDirectConeHalfAngleDeg + kSurroundWidthDeg;

std::array<double, 3> unit_of(const float* d) {
    return {static_cast<double>(d[0]), static_cast<double>(d[1]), static_cast<double>(d[2])};
}

// Mean RGB over the ring between kSurroundInnerDeg and kSurroundOuterDeg around `centre`.
Rgb ring_mean_rgb(const Probe& probe, const ProbeGeometry& g, const std::vector<NearSun>& near,
                 const std::array<double, 3>& centre) {
    const double cos_in = std::cos(kSurroundInnerDeg * kDeg), cos_out = std::cos(kSurroundOuterDeg * kDeg);
    std::array<NeumaierSum, 3> sum;
    NeumaierSum sr;
    for (const NearSun& p : near) {
        const double c = dot(g.direction(p.k), centre);
        if (c >= cos_in || c < cos_out) continue;
        const double omega = g.solid_angle_sr(p.k);
        const float* rgb = &probe.rgb_cd_m2[3 * g.pixel_index(p.k)];
        for (std::size_t ch = 0; ch < 3; ++ch) sum[ch].add(static_cast<double>(rgb[ch]) * omega);
        sr.add(omega);
    }
    if (!(sr.value() > 0.0)) return {0.0, 0.0, 0.0};
    return {sum[0].value() / sr.value(), sum[1].value() / sr.value(), sum[2].value() / sr.value()};
}

// The energy-weighted direction of the excess over the surround within a small radius of the peak.
std::optional<std::array<double, 3>> excess_centroid(const ProbeGeometry& g,
                                                     const std::vector<NearSun>& near, const NearSun& peak,
                                                     double surround_cd_m2) {
    const double pixel_deg = 90.0 / g.fisheye().radius_px;
    const double radius_deg = std::max(1.0, 2.5 * pixel_deg);
    const double cos_r = std::cos(radius_deg * kDeg);
    const auto p = unit_of(g.direction(peak.k));
    NeumaierSum x, y, z;
    for (const NearSun& q : near) {
        if (dot(g.direction(q.k), p) < cos_r) continue;
        const double excess = (q.luminance_cd_m2 - surround_cd_m2) * g.solid_angle_sr(q.k);
        if (!(excess > 0.0)) continue;
        const float* d = g.direction(q.k);
        x.add(excess * d[0]);
        y.add(excess * d[1]);
        z.add(excess * d[2]);
    }
    const double n = std::sqrt(x.value() * x.value() + y.value() * y.value() + z.value() * z.value());
    if (!(n > 0.0)) return std::nullopt;
    return std::array<double, 3>{x.value() / n, y.value() / n, z.value() / n};
}

}  // namespace

SunMeasurement measure_sun(const Probe& probe, const ProbeGeometry& g, const std::vector<NearSun>& near,
                           const std::array<double, 3>& ephemeris) {
    SunMeasurement m;
    m.centre = ephemeris;
    const Rgb& w = probe.luminance_weights;
    const auto peak = std::max_element(near.begin(), near.end(), [&](const NearSun& a, const NearSun& b) {
        return a.luminance_cd_m2 < b.luminance_cd_m2;
    });
    if (peak != near.end()) {
        const Rgb ring = ring_mean_rgb(probe, g, near, unit_of(g.direction(peak->k)));
        const double ring_l = w[0] * ring[0] + w[1] * ring[1] + w[2] * ring[2];
            if (auto c = excess_centroid(g, near, *peak, ring_l)) {
            m.centroid = *c;
            m.centre = *c;
            m.centroid_found = true;
        }
    }
    const Rgb surround = ring_mean_rgb(probe, g, near, m.centre);
    m.surround_rgb = surround;
    const double surround_l = w[0] * surround[0] + w[1] * surround[1] + w[2] * surround[2];
    const double cos_cone = std::cos(kDirectConeHalfAngleDeg * kDeg);
    NeumaierSum pixels_sr;
    for (const NearSun& q : near) {
        const float* d = g.direction(q.k);
        if (dot(d, m.centre) < cos_cone) continue;
        const std::size_t o = g.pixel_index(q.k);
        const bool saturated = static_cast<Validity>(probe.validity[o]) == Validity::saturated_all;
        const double omega = g.solid_angle_sr(q.k);
        if (saturated) ++m.cone_saturated_pixels;
        const double excess = (q.luminance_cd_m2 - surround_l) * omega;
        m.excess_lx.add(excess, saturated);
        m.excess_horizontal_lx.add(excess * d[2], saturated);
        const float* rgb = &probe.rgb_cd_m2[3 * o];
        for (std::size_t ch = 0; ch < 3; ++ch) m.excess_rgb[ch].add((static_cast<double>(rgb[ch]) - surround[ch]) * omega);
        pixels_sr.add(omega);
    }
    // The pixels whose centres lie in the cone cover its solid angle only to within a pixel's width
    // around its rim (10% for a cone five pixels across): the excess over the surround, which falls to
    // nothing at the rim, is summed over them, and the surround's level over the cone's exact solid
    // angle -- unless the cone reaches below the horizon, where only its pixels count.
    const double elevation_deg = from_unit_vector(m.centre).elevation_deg;
    const bool whole_cone = elevation_deg >= kDirectConeHalfAngleDeg + 1.0 && g.calibration().horizon_min_elevation_deg.empty();
    m.cone_sr = whole_cone ? 2.0 * std::numbers::pi * (1.0 - cos_cone) : pixels_sr.value();
    m.surround_lx = surround_l * m.cone_sr;
    m.surround_horizontal_lx = m.surround_lx * std::sin(elevation_deg * kDeg);
    return m;
}


std::vector<NearSun> pixels_near_sun(const Probe& probe, const ProbeGeometry& g, const std::array<double, 3>& ephemeris) {
    const double cos_search = std::cos(kSunSearchDeg * kDeg);
    std::vector<NearSun> near;
    for (std::size_t k = 0; k < g.size(); ++k) {
        const std::size_t o = g.pixel_index(k);
        if (static_cast<Validity>(probe.validity[o]) == Validity::outside_image) continue;
        if (dot(g.direction(k), ephemeris) >= cos_search) near.push_back({k, luminance(&probe.rgb_cd_m2[3 * o], probe.luminance_weights)});
    }
    return near;
}

}  // namespace skyprobe::products_detail
