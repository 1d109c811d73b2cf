#include "skyprobe/daemon/twilight.hpp"

#include <algorithm>
#include <cmath>

namespace skyprobe::daemon {

namespace {

// The longest exposure factor the limits allow on the camera: f/wide, the longest shutter up to the
// long-exposure cap (max_exposure_s without one), the highest ISO up to max_iso.
double longest_allowed_factor(const CameraCapabilities& caps, const StrategyLimits& limits) {
    const double cap_s = std::max(limits.max_exposure_s, limits.long_exposure_cap_s);
    double longest_s = 0.0;
    for (double s : caps.shutter_speeds_s) {
        if (s <= cap_s * (1.0 + 1e-6)) longest_s = std::max(longest_s, s);
    }
    double widest = 0.0;
    for (double n : caps.f_numbers) {
        if (widest == 0.0 ||
            std::abs(std::log2(n / limits.wide_f_number)) < std::abs(std::log2(widest / limits.wide_f_number)))
            widest = n;
    }
    const int base = nearest_listed_iso(caps.isos, limits.iso);
    const int iso = highest_listed_iso(caps.isos, base, limits.max_iso);
    if (!(longest_s > 0.0) || !(widest > 0.0)) return 0.0;
    return exposure_factor(ExposureSettings{widest, longest_s, iso});
}

}  // namespace

std::optional<double> measurability_margin_stops(const SkyRadianceSummary& summary, const CameraCapabilities& caps,
                                                 const StrategyLimits& limits) {
    if (!(summary.low_dn_per_exposure > 0.0) || !(summary.high_dn_per_exposure > 0.0)) return std::nullopt;
    const double factor = longest_allowed_factor(caps, limits);
    if (!(factor > 0.0)) return std::nullopt;
    const ExposureThresholds t = limits.thresholds.scaled_to(
        summary.white_level_dn > 0 ? summary.white_level_dn : limits.thresholds.reference_white_level_dn);
    const double median_dn_per_exposure = std::sqrt(summary.low_dn_per_exposure * summary.high_dn_per_exposure);
    return std::log2(median_dn_per_exposure * factor / t.underexposed_dn);
}

void TwilightPredictor::add(double sun_elevation_deg, std::optional<double> margin_stops, bool sun_setting,
                            bool measured) {
    if (!sun_setting) {
        samples_.clear();
        unmeasured_in_a_row_ = 0;
        return;
    }
    if (measured) {
        unmeasured_in_a_row_ = 0;
    } else if (std::isfinite(sun_elevation_deg)) {
        ++unmeasured_in_a_row_;
        last_unmeasured_deg_ = sun_elevation_deg;
    }
    if (!margin_stops || !std::isfinite(sun_elevation_deg) || !std::isfinite(*margin_stops) ||
        sun_elevation_deg > kMaxElevationDeg)
        return;
    samples_.push_back({sun_elevation_deg, *margin_stops});
    while (samples_.size() > kMaxSamples) samples_.pop_front();
}

std::optional<double> TwilightPredictor::dusk_floor_deg() const {
    std::optional<double> floor = fitted_floor_deg();
    if (unmeasured_in_a_row_ >= kUnmeasurableInARow && (!floor || *floor < last_unmeasured_deg_)) {
        floor = last_unmeasured_deg_;
    }
    return floor;
}

std::optional<double> TwilightPredictor::fitted_floor_deg() const {
    if (samples_.size() < 2) return std::nullopt;
    double se = 0.0, sm = 0.0;
    for (const auto& s : samples_) {
        se += s.sun_elevation_deg;
        sm += s.margin_stops;
    }
    const double n = static_cast<double>(samples_.size());
    const double mean_e = se / n, mean_m = sm / n;
    double see = 0.0, sem = 0.0, lo = samples_.front().sun_elevation_deg, hi = lo;
    for (const auto& s : samples_) {
        see += (s.sun_elevation_deg - mean_e) * (s.sun_elevation_deg - mean_e);
        sem += (s.sun_elevation_deg - mean_e) * (s.margin_stops - mean_m);
        lo = std::min(lo, s.sun_elevation_deg);
        hi = std::max(hi, s.sun_elevation_deg);
    }
    if (hi - lo < kMinSpanDeg || !(see > 0.0)) return std::nullopt;
    const double slope = sem / see;  // stops per degree of elevation
    if (!(slope >= kMinSlopeStopsPerDeg)) return std::nullopt;
    // From the latest sample, at the line's slope (bounded): where its margin runs out.
    const Sample& last = samples_.back();
    const double fitted_margin = mean_m + slope * (last.sun_elevation_deg - mean_e);
    return last.sun_elevation_deg - fitted_margin / std::min(slope, kMaxSlopeStopsPerDeg);
}

}  // namespace skyprobe::daemon
