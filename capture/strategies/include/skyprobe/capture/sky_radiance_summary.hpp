// The planning summary: what the previous probe saw, as the predictive strategy plans from it
// (produced from a merged mosaic by hdr's summarize_for_planning).
#pragma once

#include <cstdint>

#include "skyprobe/base/clock.hpp"

namespace skyprobe {

// What the previous probe saw, in raw-referred units (DN above black per unit exposure_factor,
// vignetting included), over sky pixels: enough to plan the next bracket without metering.
struct SkyRadianceSummary {
    UtcTime captured_at{};
    double low_dn_per_exposure = 0.0;   // a low percentile of sky radiance
    double high_dn_per_exposure = 0.0;  // a high percentile of sky radiance (excluding the sun)
    // The brightest single raw site the next probe can record: when the sun's disc is the brightest
    // thing, the brightest colour's disc flux centred on one site (a small disc's brightest recorded
    // site jitters with its sub-pixel position and CFA colour), never below brightest_site.
    double peak_dn_per_exposure = 0.0;
    bool peak_is_lower_bound = false;  // a sky pixel saturated every frame
    // The brightest site the next probe can record outside the solar disc's zone (the sites its disc
    // can reach wherever it lands): the aureole just beyond the disc, or the brightest cloud or sky
    // elsewhere. Between it and peak_dn_per_exposure lies only the disc. 0 when unknown (no disc found).
    double beyond_disc_dn_per_exposure = 0.0;
    // The sites of the disc's zone (those it can reach wherever it lands): a frame that saturates more
    // saturates something besides the disc. 0 when unknown.
    std::uint64_t disc_zone_sites = 0;
    // The brightest sky site as this probe recorded it (the floor of peak_dn_per_exposure); 0 when
    // unknown.
    double brightest_site_dn_per_exposure = 0.0;
    // The white level of the camera whose DN these are; 0 when unknown (then the thresholds'
    // reference_white_level_dn is assumed until the first frame tells).
    int white_level_dn = 0;
    bool valid() const { return high_dn_per_exposure > 0.0; }
};

}  // namespace skyprobe
