#include "clear_sky_sun.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/sun_extinction.hpp"

namespace skyprobe::products_detail {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
using sun_extinction::kAlpha;
using sun_extinction::kBeta;
constexpr std::array<double, 3> kRec709Luminance{0.2126, 0.7152, 0.0722};
constexpr double kZenithSunLuminanceCdM2 = sun_extinction::kZenithLuminanceCdM2;
constexpr double kSunRadiusDeg = 0.265;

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
