// When the evening sky stops being measurable: the last probes' sky level, against what the
// darkest frame the limits allow can measure, extrapolated in sun elevation. Twilight sky radiance
// falls roughly exponentially with the sun's depression, so the margin in stops is close to linear
// in elevation over a few degrees; a least-squares line through the last few probes predicts where
// it reaches zero. Pure logic: the service feeds it and hands the result to the scheduler.
#pragma once

#include <deque>
#include <optional>

#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace skyprobe::daemon {

// In stops: how far the sky's median radiance (the geometric mean of the summary's low and high
// percentiles) lies above what the longest frame allowed (the camera's settings within `limits`,
// ISO and long exposures included) records at the underexposure threshold. Below 0 most of the
// sky is underexposed in every frame the loop may take. Empty for a summary without sky.
std::optional<double> measurability_margin_stops(const SkyRadianceSummary& summary, const CameraCapabilities& caps,
                                                 const StrategyLimits& limits);

class TwilightPredictor {
public:
    // Samples older than this many, or taken with the sun higher than kMaxElevationDeg, are left out.
    static constexpr std::size_t kMaxSamples = 6;
    static constexpr double kMaxElevationDeg = 8.0;
    // A line flatter than this (stops per degree) says nothing about when the sky will be too dark.
    static constexpr double kMinSlopeStopsPerDeg = 0.2;
    // Twilight skies dim by about two stops per degree; a steeper line (a cloud passing over the
    // last probes) is taken at this slope, so a dark cloud cannot end the evening far too early.
    static constexpr double kMaxSlopeStopsPerDeg = 4.0;
    // The samples must span at least this much elevation.
    static constexpr double kMinSpanDeg = 0.3;

    // This many unmeasurable probes in a row at dusk end the evening at the last one's elevation,
    // whatever the line says (the sky only darkens from there; one could be a passing cloud).
    static constexpr int kUnmeasurableInARow = 2;

    // One probe of the evening (the sun setting), and whether its sky was measured (archived); a
    // probe at dawn starts a new evening. A probe without a margin (no sky summary) counts only
    // for `measured`.
    void add(double sun_elevation_deg, std::optional<double> margin_stops, bool sun_setting, bool measured);
    // The elevation where the margin reaches 0, or where kUnmeasurableInARow probes were not
    // measured when that is higher; empty while neither allows a prediction.
    std::optional<double> dusk_floor_deg() const;
    std::size_t samples() const { return samples_.size(); }

private:
    struct Sample {
        double sun_elevation_deg;
        double margin_stops;
    };
    std::optional<double> fitted_floor_deg() const;
    std::deque<Sample> samples_;
    int unmeasured_in_a_row_ = 0;
    double last_unmeasured_deg_ = 0.0;
};

}  // namespace skyprobe::daemon
