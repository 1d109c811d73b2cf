// The planning summary the predictive strategy reads from the previous probe's merged mosaic.
#pragma once

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/sky_radiance_summary.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe {

// What the next probe's plan needs (raw-referred: DN above black per unit exposure_factor, vignetting
// included) over sky pixels (inside the circle, above the horizon mask). Percentiles come from a log
// histogram (1/16-octave bins): low = 0.1th, high = 99.9th (the sun disc is far below 0.1% of the sky).
// Vignetting is multiplied back with the darkest of the merged apertures for `low` and the brightest for
// `high`/`peak`, so the plan errs towards covering both ends. peak_is_lower_bound when any sky pixel
// saturated every frame. brightest_site is the brightest sky site as recorded; peak is the larger of it
// and estimate_disc_peak around it (the brightest site the next probe's disc can give wherever it
// lands: stable against the disc's sub-pixel position and colour, where the recorded one jitters).
// beyond_disc is, with a disc found, the brightest the next probe can record outside its disc's zone
// (the sites within the disc's larger semi-axis plus a pixel of its centre): the brightest sky site
// beyond the zone, and the aureole's brightest just outside it extrapolated a pixel nearer the disc
// at the aureole's own slope (the next disc's centre estimate may sit that much nearer a site).
SkyRadianceSummary summarize_for_planning(const MergedMosaic& mosaic, const Calibration& calibration,
                                          UtcTime captured_at);
inline constexpr double kPlanningLowPercentile = 0.001;
inline constexpr double kPlanningHighPercentile = 0.999;

}  // namespace skyprobe
