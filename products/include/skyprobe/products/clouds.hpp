// Clouds from the calibrated radiance and colour against a Perez/Preetham clear sky at the probe's sun
// position (its turbidity fitted to the clearest-looking part of the sky): a cloud is whiter (its
// blue-to-red ratio nearer the colour of the light on the cloud bases) or darker than half the clear
// sky's radiance. The sun's surround, bright and white on a clear day too, is not called cloud, since
// the clear model has the same circumsolar whitening. See products/README.md for what it can and
// cannot see.
#pragma once

#include <cstdint>
#include <vector>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"

namespace skyprobe {

enum class CloudClass : std::uint8_t {
    clear = 0,
    cloud = 1,
    not_sky = 2,   // outside the image circle or below the horizon mask
    unknown = 3,   // no valid sample (saturated or underexposed in every frame) or within the sun's cone
};

// One CloudClass per probe pixel, row-major.
struct CloudMask {
    int width_px = 0;
    int height_px = 0;
    std::vector<std::uint8_t> classes;
};

struct CloudDetection {
    MeasuredValue fraction;  // cloud solid angle over classified sky solid angle
    CloudMask mask;
};

// n/a when the sun is more than 6° below the horizon (no daylight colour to read) or no sky pixel has
// a valid sample.
CloudDetection detect_clouds(const Probe& probe, const ProbeGeometry& geometry, const SunPosition& sun);

}  // namespace skyprobe
