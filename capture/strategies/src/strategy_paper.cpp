// `paper`: the adaptive loop of Stumpfel et al. 2004, section 4, as written:
//
//   imageA = TakePhoto(F4, Av);
//   tooDark = imageA.IsUnderExposed(); tooBright = imageA.IsSaturated();
//   exposeTime = imageA.GetTv() * 8;
//   while (tooDark)   { image = TakePhoto(F4, exposeTime);  exposeTime *= 8; tooDark = image.IsUnderExposed(); }
//   exposeTime = imageA.GetTv() * 2;
//   while (tooBright) { image = TakePhoto(F16, exposeTime); exposeTime /= 8; tooBright = image.IsSaturated(); }
//
// Our additions, none of which change a decision the pseudo-code makes inside the camera's range:
// exposures are tracked as ideal exposure factors and snapped only when asking the camera (the
// spacing stays 3 stops on average, the snap error never accumulates); a loop whose next frame
// falls outside the camera's shutter range or max_exposure_s takes one clamped frame at the limit
// if that still adds at least kMinUsefulExtensionStops, then stops and flags the probe; max_frames
// caps the whole sequence. Without an Av mode the metering frame comes from SoftwareMeter; so it
// does when the camera's own metering frame reads more than kMeterTrustStops from the software
// meter's target (a body that accepts Av but does not meter, or one fooled that far): the
// frame is the software meter's first trial, and imageA is taken at the exposure its measured ratio
// gives (a bounded number of trials) instead of being found by ×8 steps.
#include "strategy_paper.hpp"

#include <cmath>

#include <spdlog/spdlog.h>

namespace skyprobe::strategy_detail {

namespace {

// How far a camera-metered frame may read from the software meter's target and still count as
// metered. A working meter reads the frame its own way: the sun's glare pulls it well below the
// software meter's mid-grey (the simulator's, at a clear noon, 3.2 stops; with a sun 30 times
// brighter than the ND filter was chosen for, 6.8 stops), and the paper's loop takes it from
// there as written. A body that does not meter reads 11 stops or more off (1/8000 s where the sky
// wants 1/4 s).
constexpr double kMeterTrustStops = 8.0;

// The centre-weighted mean of a camera-metered frame, in stops from kSoftwareMeterTargetFraction of
// its raw range (positive: brighter).
double stops_from_meter_target(const RawFrame& frame) {
    const double range_dn = std::max(1, frame.white_level_dn - std::max(0, frame.black_level_dn));
    const double mean_dn = std::max(centre_weighted_mean_dn(frame), 1e-3);
    return std::log2(mean_dn / (kSoftwareMeterTargetFraction * range_dn));
}

}  // namespace

PaperStrategy::PaperStrategy(const CameraCapabilities& caps, const StrategyLimits& limits)
    : limits_(limits), ladder_(caps, limits) {
    if (!ladder_.aperture_priority()) meter_.emplace(ladder_);
}

std::optional<PlannedFrame> PaperStrategy::next() {
    if (phase_ == Phase::done) return std::nullopt;
    if (record_.frames() >= limits_.max_frames) {
        finish_at_frame_limit();
        return std::nullopt;
    }
    switch (phase_) {
        case Phase::meter:
            return meter_request();
        case Phase::dark:
            if (auto f = dark_step()) return f;
            [[fallthrough]];
        case Phase::bright:
            phase_ = Phase::bright;
            if (auto f = bright_step()) return f;
            phase_ = Phase::done;
            return std::nullopt;
        case Phase::done:
            break;
    }
    return std::nullopt;
}

std::optional<PlannedFrame> PaperStrategy::meter_request() const {
    if (meter_) {
        if (auto trial = meter_->next_trial()) return PlannedFrame{*trial, "meter_trial"};
        CaptureRequest r{ladder_.wide_f_number(), meter_->metered_shutter_s(), ladder_.iso()};
        return PlannedFrame{r, "meter"};
    }
    // Aperture priority: the camera meters (centre-weighted average) and reports the Tv it chose.
    CaptureRequest r{ladder_.wide_f_number(), std::nullopt, ladder_.iso(), ladder_.longest_shutter_s()};
    return PlannedFrame{r, "meter"};
}

std::optional<PlannedFrame> PaperStrategy::dark_step() {
    if (!too_dark_) return std::nullopt;
    const auto step = ladder_.at(ladder_.wide_f_number(), dark_ideal_factor_);
    if (record_.stops_beyond_longest(step.exposure_factor) < kMinUsefulExtensionStops) {
        // The camera (or max_exposure_s) cannot go meaningfully longer, and the sky is still dark.
        add_flag(flags_, ProbeFlag::shadows_underexposed);
        spdlog::debug("event=strategy_limit strategy=paper end=long factor={}", step.exposure_factor);
        too_dark_ = false;
        return std::nullopt;
    }
    return PlannedFrame{step.request, "underexposed"};
}

std::optional<PlannedFrame> PaperStrategy::bright_step() {
    if (!too_bright_) return std::nullopt;
    const auto step = ladder_.at(ladder_.narrow_f_number(), bright_ideal_factor_);
    if (record_.stops_below_shortest(step.exposure_factor) < kMinUsefulExtensionStops) {
        add_flag(flags_, ProbeFlag::sun_clipped);
        spdlog::debug("event=strategy_limit strategy=paper end=short factor={}", step.exposure_factor);
        too_bright_ = false;
        return std::nullopt;
    }
    return PlannedFrame{step.request, "saturated"};
}

void PaperStrategy::observe(const RawFrame& frame, const FrameAnalysis& analysis) {
    switch (phase_) {
        case Phase::meter:
            if (meter_ && !meter_->done()) {
                record_.add(frame, analysis);
                meter_->observe(frame);
                if (!meter_->done() || !meter_->reuses_trial()) return;
                // The trial frame already is at the metered shutter: it serves as imageA.
            } else {
                record_.add(frame, analysis);
                if (!meter_ && std::abs(stops_from_meter_target(frame)) > kMeterTrustStops) {
                    spdlog::info(
                        "event=meter_distrusted strategy=paper shutter_s={} stops_from_target={:.1f} "
                        "note=\"the camera's metering frame is far from mid-grey: metering in software\"",
                        frame.settings.shutter_s, stops_from_meter_target(frame));
                    meter_.emplace(ladder_);
                    meter_->observe(frame);
                    if (!meter_->done() || !meter_->reuses_trial()) return;
                }
            }
            observe_image_a(frame, analysis);
            return;
        case Phase::dark:
            record_.add(frame, analysis);
            dark_ideal_factor_ *= 8.0;
            too_dark_ = analysis.underexposed;
            return;
        case Phase::bright:
            record_.add(frame, analysis);
            bright_ideal_factor_ /= 8.0;
            too_bright_ = analysis.saturated;
            return;
        case Phase::done:
            record_.add(frame, analysis);
            return;
    }
}

void PaperStrategy::observe_image_a(const RawFrame& frame, const FrameAnalysis& analysis) {
    too_dark_ = analysis.underexposed;
    too_bright_ = analysis.saturated;
    const double a_factor = exposure_factor(frame.settings);
    // exposeTime = Tv·8 at f/4; then Tv·2 at f/16, i.e. (2/16²)/(1/4²) = 1/8 of imageA's exposure.
    dark_ideal_factor_ = a_factor * 8.0;
    bright_ideal_factor_ = a_factor / 8.0;
    phase_ = Phase::dark;
}

void PaperStrategy::finish_at_frame_limit() {
    if (phase_ != Phase::done && (too_dark_ || too_bright_ || phase_ == Phase::meter)) {
        add_flag(flags_, ProbeFlag::frame_limit_reached);
        if (too_dark_) add_flag(flags_, ProbeFlag::shadows_underexposed);
        if (too_bright_) add_flag(flags_, ProbeFlag::sun_clipped);
    }
    phase_ = Phase::done;
}

std::vector<std::string> PaperStrategy::flags() const { return flags_; }

}  // namespace skyprobe::strategy_detail
