// `predictive`: plan the bracket from the previous probe's radiance summary instead of metering.
//
// A frame at exposure factor E records radiance L (DN per unit exposure factor) as L·E DN, and is
// usable between the underexposure and saturation thresholds. The plan is the fewest frames 3 stops
// apart whose shortest keeps the brightest radiance (the sun's peak when it was measured, else the
// high percentile) below saturated_dn and whose longest lifts the low percentile above
// underexposed_dn, each with predictive_margin_stops of headroom (the sky moves between probes);
// slack left over by rounding to whole 3-stop steps is split between the two ends.
//
// Frames are shot shortest first and checked as they arrive, with the `paper` rules:
//  * the shortest frame still saturated → extend shorter at the narrow aperture in ÷8 steps;
//  * a frame no longer underexposed → the longer frames planned after it are not needed;
//  * the longest frame still underexposed → extend longer in ×8 steps.
// Limits (camera range, max_exposure_s, max_frames) end an extension with the same flags as `paper`.
//
// The thresholds are scaled to the camera's white level (ExposureThresholds::scaled_to), taken
// from the summary; a summary that does not say is planned at the reference white level, and
// the frames still to come are re-planned as soon as the first frame tells the real one.
#include "strategy_predictive.hpp"

#include <algorithm>
#include <cmath>

#include <spdlog/spdlog.h>

namespace skyprobe::strategy_detail {

std::vector<double> plan_exposure_factors(const SkyRadianceSummary& summary, const ExposureLadder& ladder,
                                          const StrategyLimits& limits, int white_level_dn) {
    const double margin = std::exp2(limits.predictive_margin_stops);
    const ExposureThresholds thresholds = limits.thresholds.scaled_to(white_level_dn);
    const double sat_dn = thresholds.saturated_dn, under_dn = thresholds.underexposed_dn;
    const double low = std::max(summary.low_dn_per_exposure, 1e-300);
    const double brightest = std::max(summary.high_dn_per_exposure, summary.peak_dn_per_exposure);
    const double min_f = ladder.min_exposure_factor(), max_f = ladder.max_exposure_factor();
    // The shortest frame may be no longer than `shortest`, the longest no shorter than `longest`;
    // neither can leave the camera's range (the verification flags what that costs). A peak that
    // saturated every frame is only a lower bound: plan the shortest frame the camera has.
    const double shortest =
        summary.peak_is_lower_bound ? min_f : std::clamp(sat_dn / margin / brightest, min_f, max_f);
    const double longest = std::clamp(under_dn * margin / low, min_f, max_f);
    if (longest <= shortest) return {std::sqrt(shortest * longest)};  // one frame, centred in its window
    const double span_stops = std::log2(longest / shortest);
    const int steps = static_cast<int>(std::ceil(span_stops / 3.0 - 1e-9));
    // Rounding up to whole 3-stop steps leaves slack: split it between the two ends.
    const double slack_stops = 3.0 * steps - span_stops;
    const double first = std::max(min_f, shortest * std::exp2(-slack_stops / 2.0));
    std::vector<double> factors;
    for (int k = 0; k <= steps; ++k) factors.push_back(std::min(max_f, first * std::exp2(3.0 * k)));
    return factors;
}

PredictiveStrategy::PredictiveStrategy(const CameraCapabilities& caps, const StrategyLimits& limits,
                                       const std::optional<SkyRadianceSummary>& previous, UtcTime now)
    : limits_(limits), ladder_(caps, limits) {
    const char* why = nullptr;
    if (!previous || !previous->valid()) {
        why = "no_previous_summary";
    } else {
        const auto age = now - previous->captured_at;
        if (age > limits.predictive_max_gap || age < -limits.predictive_max_gap) why = "previous_summary_stale";
    }
    if (why) {
        spdlog::info("event=strategy_fallback strategy=predictive to=paper reason={}", why);
        fallback_ = std::make_unique<PaperStrategy>(caps, limits);
        add_flag(flags_, "fell_back_to_paper");
        return;
    }
    summary_ = *previous;
    planned_white_level_dn_ =
        previous->white_level_dn > 0 ? previous->white_level_dn : limits_.thresholds.reference_white_level_dn;
    planned_ = plan_exposure_factors(*previous, ladder_, limits_, planned_white_level_dn_);
    spdlog::debug("event=strategy_plan strategy=predictive frames={} shortest_factor={} longest_factor={}",
                  planned_.size(), planned_.front(), planned_.back());
}

std::optional<PlannedFrame> PredictiveStrategy::next() {
    if (fallback_) return fallback_->next();
    if (done_) return std::nullopt;
    const bool wants_more = extending_short_ || next_planned_ < planned_.size() || extending_long_;
    if (wants_more && record_.frames() >= limits_.max_frames) {
        add_flag(flags_, "frame_limit_reached");
        if (extending_short_ || (record_.frames() > 0 && record_.shortest_saturated())) add_flag(flags_, "sun_clipped");
        if (extending_long_ || next_planned_ < planned_.size()) {
            if (record_.frames() > 0 && record_.longest_underexposed()) add_flag(flags_, "shadows_underexposed");
        }
        done_ = true;
        return std::nullopt;
    }
    if (extending_short_) {
        const auto step = ladder_.at(ladder_.narrow_f_number(), short_ideal_factor_);
        if (record_.stops_below_shortest(step.exposure_factor) >= kMinUsefulExtensionStops) {
            pending_ = Pending::short_extension;
            return PlannedFrame{step.request, "saturated"};
        }
        add_flag(flags_, "sun_clipped");
        extending_short_ = false;
    }
    if (next_planned_ < planned_.size()) {
        const double f = planned_[next_planned_];
        pending_ = Pending::planned;
        return PlannedFrame{ladder_.at(ladder_.aperture_for(f), f).request, "plan"};
    }
    if (extending_long_) {
        const auto step = ladder_.at(ladder_.wide_f_number(), long_ideal_factor_);
        if (record_.stops_beyond_longest(step.exposure_factor) >= kMinUsefulExtensionStops) {
            pending_ = Pending::long_extension;
            return PlannedFrame{step.request, "underexposed"};
        }
        add_flag(flags_, "shadows_underexposed");
        extending_long_ = false;
    }
    done_ = true;
    return std::nullopt;
}

void PredictiveStrategy::replan_for_white_level(int white_level_dn) {
    // The plan was made for another white level: plan again, and keep of the new plan only the
    // frames longer than any taken so far (the frame just taken stays the current entry; a
    // shorter end is the extension rules' business, as for any surprise).
    const std::vector<double> replanned = plan_exposure_factors(*summary_, ladder_, limits_, white_level_dn);
    spdlog::info("event=strategy_replan strategy=predictive reason=white_level planned_for={} camera={}",
                 planned_white_level_dn_, white_level_dn);
    planned_white_level_dn_ = white_level_dn;
    std::vector<double> remaining(planned_.begin(), planned_.begin() + static_cast<std::ptrdiff_t>(next_planned_) + 1);
    for (double f : replanned) {
        if (record_.stops_beyond_longest(ladder_.at(ladder_.aperture_for(f), f).exposure_factor) >=
            kMinUsefulExtensionStops) {
            remaining.push_back(f);
        }
    }
    planned_ = std::move(remaining);
}

void PredictiveStrategy::observe(const RawFrame& frame, const FrameAnalysis& analysis) {
    if (fallback_) {
        fallback_->observe(frame, analysis);
        return;
    }
    record_.add(frame, analysis);
    // A white level within 1% of the planned one moves the thresholds by less than a camera's
    // snapping does (16383 against the reference 16380, say): not worth a new plan.
    if (pending_ == Pending::planned && frame.white_level_dn > 0 &&
        std::abs(std::log2(static_cast<double>(frame.white_level_dn) / planned_white_level_dn_)) > 0.0144) {
        replan_for_white_level(frame.white_level_dn);
    }
    switch (pending_) {
        case Pending::planned: {
            const double ideal = planned_[next_planned_];
            const bool first = next_planned_ == 0;
            const bool last = next_planned_ + 1 == planned_.size();
            ++next_planned_;
            if (first && analysis.saturated) {
                // The plan expected this frame to hold the brightest sky: brighter than planned.
                extending_short_ = true;
                short_ideal_factor_ = ideal / 8.0;
                add_flag(flags_, "plan_extended");
            }
            if (!analysis.underexposed && !last) {
                // All sky is already above the underexposure threshold: longer frames add nothing.
                spdlog::debug("event=strategy_prune strategy=predictive skipped={}", planned_.size() - next_planned_);
                next_planned_ = planned_.size();
            } else if (last && analysis.underexposed) {
                extending_long_ = true;
                long_ideal_factor_ = ideal * 8.0;
                add_flag(flags_, "plan_extended");
            }
            break;
        }
        case Pending::short_extension:
            short_ideal_factor_ /= 8.0;
            extending_short_ = analysis.saturated;
            break;
        case Pending::long_extension:
            long_ideal_factor_ *= 8.0;
            extending_long_ = analysis.underexposed;
            break;
        case Pending::none:
            break;
    }
    pending_ = Pending::none;
}

std::vector<std::string> PredictiveStrategy::flags() const {
    if (!fallback_) return flags_;
    auto flags = flags_;
    for (const auto& f : fallback_->flags()) add_flag(flags, f);
    return flags;
}

}  // namespace skyprobe::strategy_detail
