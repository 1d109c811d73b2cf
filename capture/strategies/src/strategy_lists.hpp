#pragma once

#include <memory>
#include <string>
#include <vector>

#include "strategy_internal.hpp"

namespace skyprobe::strategy_detail {

// Shoots a fixed list in order; flags what even its extremes could not cover.
class ListStrategy final : public ExposureStrategy {
public:
    ListStrategy(std::string name, std::vector<PlannedFrame> frames);
    std::string name() const override { return name_; }
    std::optional<PlannedFrame> next() override;
    void observe(const RawFrame& frame, const FrameAnalysis& analysis) override;
    std::vector<std::string> flags() const override;

private:
    std::string name_;
    std::vector<PlannedFrame> frames_;
    std::size_t next_index_ = 0;
    SequenceRecord record_;
};

std::unique_ptr<ExposureStrategy> make_fixed_strategy(const CameraCapabilities& caps, const StrategyLimits& limits);
std::unique_ptr<ExposureStrategy> make_bracket1_strategy(const CameraCapabilities& caps,
                                                         const StrategyLimits& limits);

}  // namespace skyprobe::strategy_detail
