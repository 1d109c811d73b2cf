// Shared machinery of the exposure strategies (private to capture/).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/probe_flag.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace skyprobe::strategy_detail {

// A clamped frame at a camera or exposure limit is still taken when it extends the range covered
// so far by at least about one camera step (1/3 stop; nominal values like 1/6400 → 1/8000 are 0.32):
// that last fraction of a stop can be exactly what keeps the sun below saturation. Anything less
// is a repeat and ends the loop there.
constexpr double kMinUsefulExtensionStops = 0.3;

// Exposure factor of a request (as exposure_factor(), ISO included).
double exposure_factor_of(const CaptureRequest& r);

// The camera's settings within the strategy's limits, addressed by ideal exposure factor
// (t / N² · ISO/100). Strategies track the ideal factor in stops and only snap when asking the
// camera, so snapping errors never accumulate along a sequence. Beyond max_exposure_s at the base
// ISO a request gains ISO (the lowest listed one that reaches the factor within max_exposure_s, up
// to limits.max_iso), then lengthens up to limits.long_exposure_cap_s at the highest of those ISOs.
class ExposureLadder {
public:
    ExposureLadder(const CameraCapabilities& caps, const StrategyLimits& limits);

    // How an ideal shutter becomes a listed one: the nearest (in stops), or the nearest that does
    // not expose more (a frame whose job is to keep something under saturation) or less (one whose
    // job is to lift something above underexposure) than the ideal. Where no listed speed lies on
    // the asked side, the nearest.
    enum class Rounding { nearest, no_longer, no_shorter };

    struct Step {
        CaptureRequest request;
        double exposure_factor = 0.0;  // of the snapped request
        bool clamped = false;          // the ideal shutter lay outside [shortest, longest]
    };
    // The request for `ideal_exposure_factor` at aperture `f_number`, snapped to the camera by
    // `rounding`.
    Step at(double f_number, double ideal_exposure_factor, Rounding rounding = Rounding::nearest) const;
    // predictive / bracket1: the aperture for an exposure, wide unless that needs a shutter shorter
    // than limits.shortest_wide_shutter_s (or narrow cannot reach it within the longest shutter).
    double aperture_for(double ideal_exposure_factor) const;

    double wide_f_number() const { return wide_f_; }
    double narrow_f_number() const { return narrow_f_; }
    int iso() const { return iso_; }
    double shortest_shutter_s() const { return allowed_.shutter_speeds_s.front(); }
    double longest_shutter_s() const { return allowed_.shutter_speeds_s.back(); }
    double min_exposure_factor() const;  // shortest shutter at the narrow aperture
    double max_exposure_factor() const;  // longest allowed shutter at the wide aperture, base ISO
    // The same at the highest ISO the limits allow (what a plan may reach without long exposures),
    // and with the longest shutter up to long_exposure_cap_s (what an extension may reach).
    double max_gained_exposure_factor() const;
    double max_long_exposure_factor() const;
    int max_iso() const { return isos_.back(); }
    // The ISOs a frame may use, ascending, from the base ISO.
    const std::vector<int>& isos() const { return isos_; }
    bool aperture_priority() const { return allowed_.aperture_priority; }
    const CameraCapabilities& allowed() const { return allowed_; }

private:
    CameraCapabilities allowed_;  // the camera's lists, shutter speeds cut at limits.max_exposure_s
    CameraCapabilities long_;     // the same, shutter speeds cut at the long-exposure cap instead
    std::vector<int> isos_;       // base ISO first, then the listed ones up to limits.max_iso
    StrategyLimits limits_;
    double wide_f_ = 4.0;
    double narrow_f_ = 16.0;
    int iso_ = 100;
};

// Remembers the extremes of a sequence: the shortest and longest exposure taken and how those
// frames came out, for the end-of-sequence flags.
class SequenceRecord {
public:
    void add(const RawFrame& frame, const FrameAnalysis& analysis);
    int frames() const { return frames_; }
    double shortest_factor() const { return shortest_factor_; }
    double longest_factor() const { return longest_factor_; }
    bool shortest_saturated() const { return shortest_saturated_; }
    bool longest_underexposed() const { return longest_underexposed_; }
    // How many stops `factor` extends beyond the covered range (positive: outside it).
    double stops_beyond_longest(double factor) const;
    double stops_below_shortest(double factor) const;

private:
    int frames_ = 0;
    double shortest_factor_ = 0.0;
    double longest_factor_ = 0.0;
    bool shortest_saturated_ = false;
    bool longest_underexposed_ = false;
};


// Chooses the next f/4 exposure when a camera cannot meter itself (no Av mode): trial frames at a
// guessed shutter, read with centre_weighted_mean_dn(), until one is readable; then the shutter that
// places the mean at kSoftwareMeterTargetFraction of the raw range.
class SoftwareMeter {
public:
    SoftwareMeter(const ExposureLadder& ladder, int max_trials = 3);
    // The next trial, or empty once metered (or out of trials: then the best guess stands).
    std::optional<CaptureRequest> next_trial() const;
    void observe(const RawFrame& frame);
    bool done() const { return metered_shutter_s_.has_value(); }
    // The metered shutter (snapped). The trial frame itself serves as imageA when it was already
    // taken at that shutter (reuses_trial()).
    double metered_shutter_s() const { return *metered_shutter_s_; }
    bool reuses_trial() const { return reuses_trial_; }

private:
    const ExposureLadder& ladder_;
    int max_trials_;
    int trials_ = 0;
    double trial_shutter_s_;
    std::optional<double> metered_shutter_s_;
    bool reuses_trial_ = false;
};

}  // namespace skyprobe::strategy_detail
