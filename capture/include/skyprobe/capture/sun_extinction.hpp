// The unoccluded sun's colour and brightness against air mass, one model for the simulator and the
// sky products: Lalonde et al. 2010, eqs. 4-5 and Table 1 (fit to Stumpfel et al.'s HDR sky
// database), per RGB channel alpha * exp(-beta * m) with m the Kasten-Young air mass
// (capture/ephemeris.hpp).
#pragma once

#include <array>

namespace skyprobe::sun_extinction {

inline constexpr std::array<double, 3> kAlpha{1.4243e10, 1.4463e10, 1.3e10};  // R, G, B
inline constexpr std::array<double, 3> kBeta{0.2187, 0.2399, 0.2889};        // per unit air mass
// Mean luminance of the disc at the zenith (air mass 1), cd/m²: the level Table 1's colour is
// scaled to.
inline constexpr double kZenithLuminanceCdM2 = 1.6e9;

}  // namespace skyprobe::sun_extinction
