#include "gain_options.hpp"

#include <cmath>
#include <string>

namespace skyprobe::cli {

void apply_gain_options(const Options& o, StrategyLimits& limits) {
    if (o.has("--max-iso")) {
        const long long iso = o.integer("--max-iso", limits.max_iso);
        if (iso < 25 || iso > 409600)
            throw UsageError("--max-iso must be between 25 and 409600, not " + std::to_string(iso));
        limits.max_iso = static_cast<int>(iso);
    }
    if (o.has("--long-exposure-cap")) {
        const double cap_s = o.number("--long-exposure-cap", limits.long_exposure_cap_s);
        if (!(cap_s > 0.0) || cap_s > 60.0 || !std::isfinite(cap_s)) {
            throw UsageError("--long-exposure-cap must be between 0 and 60 s");
        }
        limits.long_exposure_cap_s = cap_s;
    }
}

}  // namespace skyprobe::cli
