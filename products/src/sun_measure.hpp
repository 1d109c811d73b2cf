// Internal: the sun as the pixels near it show it, shared by the products and the lat-long export.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "skyprobe/hdr/integrals.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/probe_geometry.hpp"

namespace skyprobe::products_detail {

// A table direction (float) dotted with a unit vector, in double.
inline double dot(const float* d, const std::array<double, 3>& v) {
    return static_cast<double>(d[0]) * v[0] + static_cast<double>(d[1]) * v[1] + static_cast<double>(d[2]) * v[2];
}
// Luminance (cd/m²) of one probe pixel's RGB by the probe's weights.
inline double luminance(const float* rgb, const Rgb& w) {
    return w[0] * static_cast<double>(rgb[0]) + w[1] * static_cast<double>(rgb[1]) + w[2] * static_cast<double>(rgb[2]);
}

// The sun is looked for this far from the ephemeris: a drifting north or lens centre moves it by a
// degree or two before anything else notices.
inline constexpr double kSunSearchDeg = 10.0;

// A pixel near the sun, kept from the main pass.
struct NearSun {
    std::size_t k;
    double luminance_cd_m2;
};


// The geometry's pixels within kSunSearchDeg of `ephemeris` (a unit vector, x east, y north, z up).
std::vector<NearSun> pixels_near_sun(const Probe& probe, const ProbeGeometry& g, const std::array<double, 3>& ephemeris);

// A sum and whether a saturated pixel took part in it.
struct FlaggedSum {
    NeumaierSum sum;
    bool lower_bound = false;
    void add(double v, bool saturated) {
        sum.add(v);
        lower_bound = lower_bound || saturated;
    }
};

// What the pixels near the sun say about it.
struct SunMeasurement {
    std::array<double, 3> centroid{0.0, 0.0, 1.0};  // the excess's energy-weighted direction
    bool centroid_found = false;
    // Over the direct cone around `centre` (the centroid when there is an excess, else the ephemeris):
    std::array<double, 3> centre{0.0, 0.0, 1.0};
    Rgb surround_rgb{0.0, 0.0, 0.0};    // the mean of the ring just outside the cone
    FlaggedSum excess_lx;               // ∫ (L − surround) dΩ: the directional light
    FlaggedSum excess_horizontal_lx;    // ∫ (L − surround) cosθ dΩ
    std::array<NeumaierSum, 3> excess_rgb;
    double surround_lx = 0.0;             // the surround's luminance over the cone's solid angle
    double surround_horizontal_lx = 0.0;  // the same, cosine-weighted
    double cone_sr = 0.0;
    std::size_t cone_saturated_pixels = 0;
};
// The surround the sun's excess is measured against: a ring just outside the direct cone.
inline constexpr double kSurroundWidthDeg = 1.0;

SunMeasurement measure_sun(const Probe& probe, const ProbeGeometry& g, const std::vector<NearSun>& near,
                           const std::array<double, 3>& ephemeris);

}  // namespace skyprobe::products_detail
