#include <stdexcept>

#include "strategy_lists.hpp"
#include "strategy_paper.hpp"
#include "strategy_predictive.hpp"

namespace skyprobe {

std::unique_ptr<ExposureStrategy> make_strategy(const std::string& name, const CameraCapabilities& caps,
                                                const StrategyLimits& limits,
                                                const std::optional<SkyRadianceSummary>& previous,
                                                UtcTime now) {
    using namespace strategy_detail;
    if (name == "fixed") return make_fixed_strategy(caps, limits);
    if (name == "paper") return std::make_unique<PaperStrategy>(caps, limits);
    if (name == "predictive") return std::make_unique<PredictiveStrategy>(caps, limits, previous, now);
    if (name == "bracket1") return make_bracket1_strategy(caps, limits);
    throw std::invalid_argument("unknown exposure strategy '" + name +
                                "' (allowed: fixed, paper, predictive, bracket1)");
}

}  // namespace skyprobe
