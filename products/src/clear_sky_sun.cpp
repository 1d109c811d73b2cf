#include "clear_sky_sun.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

namespace skyprobe::products_detail {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr std::array<double, 3> kAlpha{1.4243e10, 1.4463e10, 1.3e10};  // Table 1 (R, G, B)
constexpr std::array<double, 3> kBeta{0.2187, 0.2399, 0.2889};
constexpr std::array<double, 3> kRec709Luminance{0.2126, 0.7152, 0.0722};
constexpr double kZenithSunLuminanceCdM2 = 1.6e9;
constexpr double kSunRadiusDeg = 0.265;

double kasten_young_air_mass(double zenith_deg) {
    return 1.0 / (std::cos(zenith_deg * kDeg) + 0.50572 * std::pow(96.07995 - zenith_deg, -1.6364));
}

double table_luminance(double air_mass) {
    double y = 0.0;
    for (std::size_t c = 0; c < 3; ++c) y += kRec709Luminance[c] * kAlpha[c] * std::exp(-kBeta[c] * air_mass);
    return y;
}

}  // namespace

double clear_sky_direct_normal_lx(double apparent_elevation_deg) {
    if (!(apparent_elevation_deg > -kSunRadiusDeg)) return 0.0;
    const double zenith_deg = std::min(90.0 - apparent_elevation_deg, 90.0);
    const double luminance = kZenithSunLuminanceCdM2 * table_luminance(kasten_young_air_mass(zenith_deg)) /
                             table_luminance(1.0);
    const double disc_sr = 2.0 * std::numbers::pi * (1.0 - std::cos(kSunRadiusDeg * kDeg));
    return luminance * disc_sr;
}

}  // namespace skyprobe::products_detail
