// How much of a probe's sky was measured: the share of sky pixels with a valid sample, and the
// zenith's luminance. A probe whose frames measured too little sky (dusk, dawn, a body that failed
// to expose) is not worth archiving; the daemon records the attempt instead.
#pragma once

#include <cstdint>
#include <string>

#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

struct SkyMeasure {
    std::uint64_t sky_pixels = 0;           // inside the image circle and above the horizon mask
    std::uint64_t valid_pixels = 0;         // of those, with a valid sample
    std::uint64_t underexposed_pixels = 0;  // of those, underexposed in every frame
    std::uint64_t saturated_pixels = 0;     // of those, saturated in every frame
    double valid_sky_fraction = 0.0;        // 0 when there is no sky pixel
    // Mean luminance within kZenithConeDeg of the zenith, flagged pixels included (an underexposed
    // pixel's estimate is noisy but is the best the frames hold).
    double zenith_cd_m2 = 0.0;
    bool too_dark() const { return underexposed_pixels >= saturated_pixels; }
};
inline constexpr double kZenithConeDeg = 5.0;

// Counts the probe's validity channel and averages its zenith. A probe without pixels measures 0.
SkyMeasure measure_sky(const Probe& probe);

// "too dark to measure (sun −5.2°, sky 0.3 cd/m² at the zenith)", or "too bright to measure (...)"
// when more sky pixels were saturated in every frame than underexposed.
std::string describe_unmeasurable_sky(const SkyMeasure& measure, double sun_elevation_deg);

}  // namespace skyprobe
