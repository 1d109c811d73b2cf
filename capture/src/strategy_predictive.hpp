#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "strategy_internal.hpp"
#include "strategy_paper.hpp"

namespace skyprobe::strategy_detail {

// The planned exposure factors, ascending (see strategy_predictive.cpp for the rule), for a
// camera with `white_level_dn`: the thresholds are limits.thresholds.scaled_to(white_level_dn).
std::vector<double> plan_exposure_factors(const SkyRadianceSummary& summary, const ExposureLadder& ladder,
                                          const StrategyLimits& limits, int white_level_dn);

class PredictiveStrategy final : public ExposureStrategy {
public:
    PredictiveStrategy(const CameraCapabilities& caps, const StrategyLimits& limits,
                       const std::optional<SkyRadianceSummary>& previous, UtcTime now);
    std::string name() const override { return "predictive"; }
    std::optional<PlannedFrame> next() override;
    void observe(const RawFrame& frame, const FrameAnalysis& analysis) override;
    std::vector<std::string> flags() const override;

private:
    enum class Pending { none, planned, short_extension, long_extension };

    StrategyLimits limits_;
    ExposureLadder ladder_;
    std::unique_ptr<PaperStrategy> fallback_;  // no usable previous summary
    void replan_for_white_level(int white_level_dn);

    std::optional<SkyRadianceSummary> summary_;
    int planned_white_level_dn_ = 0;  // the white level the plan's thresholds were scaled to
    std::vector<double> planned_;
    std::size_t next_planned_ = 0;
    bool extending_short_ = false;
    bool extending_long_ = false;
    double short_ideal_factor_ = 0.0;
    double long_ideal_factor_ = 0.0;
    Pending pending_ = Pending::none;
    bool done_ = false;
    SequenceRecord record_;
    std::vector<std::string> flags_;
};

}  // namespace skyprobe::strategy_detail
