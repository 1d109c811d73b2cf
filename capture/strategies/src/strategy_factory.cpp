#include <algorithm>
#include <stdexcept>

#include "strategy_lists.hpp"
#include "strategy_paper.hpp"
#include "strategy_predictive.hpp"

namespace skyprobe {

bool is_strategy_name(const std::string& name) {
    const auto& names = strategy_names();
    return std::find(names.begin(), names.end(), name) != names.end();
}

std::string strategy_name_list(const std::vector<std::string>& names) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    return list;
}

std::unique_ptr<ExposureStrategy> make_strategy(const std::string& name, const CameraCapabilities& caps,
                                                const StrategyLimits& limits,
                                                const std::optional<SkyRadianceSummary>& previous,
                                                UtcTime now) {
    using namespace strategy_detail;
    if (name == "fixed") return make_fixed_strategy(caps, limits);
    if (name == "paper") return std::make_unique<PaperStrategy>(caps, limits);
    if (name == "predictive") return std::make_unique<PredictiveStrategy>(caps, limits, previous, now);
    if (name == "bracket1") return make_bracket1_strategy(caps, limits);
    throw std::invalid_argument("unknown exposure strategy '" + name + "' (allowed: " + strategy_name_list() + ")");
}

}  // namespace skyprobe
