#pragma once

#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "strategy_internal.hpp"
#include "strategy_paper.hpp"

namespace skyprobe::strategy_detail {

// The DN the plan's longest frame lifts the summary's low percentile to: the larger of
// underexposed_dn·2^predictive_margin_stops and the noise target, saturated_dn shifted down by
// predictive_shadow_target_stops_below_saturation. `scaled` are the thresholds at the camera's white level.
double shadow_end_dn(const StrategyLimits& limits, const ExposureThresholds& scaled);

// The exposure factor that lifts the summary's low percentile to shadow_end_dn, within the camera's
// range and max_exposure_s.
double longest_needed_factor(const SkyRadianceSummary& summary, const ExposureLadder& ladder,
                             const StrategyLimits& limits, int white_level_dn);

// The index into `factors` (a plan, ascending) of the frame shot first: the one whose usable
// window [underexposed_dn/E, saturated_dn/E] is centred, in stops, nearest the geometric mean of
// the summary's low and high percentiles (on a tie the shorter). `thresholds` already scaled.
std::size_t first_frame_index(const SkyRadianceSummary& summary, const std::vector<double>& factors,
                              const ExposureThresholds& thresholds);

class PredictiveStrategy final : public ExposureStrategy {
public:
    PredictiveStrategy(const CameraCapabilities& caps, const StrategyLimits& limits,
                       const std::optional<SkyRadianceSummary>& previous, UtcTime now);
    std::string name() const override { return "predictive"; }
    std::optional<PlannedFrame> next() override;
    void observe(const RawFrame& frame, const FrameAnalysis& analysis) override;
    std::vector<std::string> flags() const override;

private:
    enum class Pending { none, first, shorter, longer, short_extension, long_extension };

    StrategyLimits limits_;
    ExposureLadder ladder_;
    std::unique_ptr<PaperStrategy> fallback_;  // no usable previous summary
    // A frame showed another white level than planned: the frames still to come follow a plan for it.
    void replan_for_white_level(int white_level_dn);
    PlannedFrame planned_frame(double ideal_factor, Pending kind);
    // The widest gap of the sun block at the planned white level: the disc's gap is filled at it and
    // the sun's extension steps by it.
    double sun_block_gap_stops() const;
    // After a frame at `ideal_factor`: what it says about the frames still planned on its side.
    void close_sun_side(bool saturated, double ideal_factor);
    // `expected_underexposed`: the summary's low percentile falls below underexposed_dn at that frame.
    void close_shadow_side(bool underexposed, double ideal_factor, bool expected_underexposed);
    bool plan_expected_underexposed(double exposure_factor) const;
    // After a saturated frame toward the sun whose next planned frame is the disc's own (further below
    // than the sun block's gap): when it saturated more sites than the disc's zone holds, frames at
    // the sun block's gap are added down to the disc's.
    void fill_the_discs_gap_unless_only_the_disc_saturates(const FrameAnalysis& analysis, double ideal_factor);

    std::optional<SkyRadianceSummary> summary_;
    int planned_white_level_dn_ = 0;  // the white level the plan's thresholds were scaled to
    double first_factor_ = 0.0;       // the plan's frame nearest the sky's bulk, shot first
    double dim_sky_factor_ = 0.0;     // where the plan's longest frame puts the dim sky (planned_step)
    std::deque<double> shorter_;      // planned frames still to shoot toward the sun, descending
    std::deque<double> longer_;       // planned frames still to shoot toward the shadows, ascending
    bool first_taken_ = false;
    bool extending_short_ = false;
    bool extending_long_ = false;
    double short_ideal_factor_ = 0.0;
    double long_ideal_factor_ = 0.0;
    double pending_ideal_factor_ = 0.0;  // the planned frame awaiting observe()
    Pending pending_ = Pending::none;
    bool done_ = false;
    SequenceRecord record_;
    std::vector<std::string> flags_;
};

}  // namespace skyprobe::strategy_detail
