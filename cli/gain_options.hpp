// How far the exposure loop may go beyond max_exposure_s, on the command line of `capture` and
// `bench`: --max-iso N (raise ISO up to the camera's highest listed ISO at or below N) and
// --long-exposure-cap S (then lengthen frames up to S seconds, flagged long_exposure).
#pragma once

#include "skyprobe/capture/strategy.hpp"
#include "skyprobe/base/options.hpp"

namespace skyprobe::cli {

// Sets limits.max_iso and limits.long_exposure_cap_s from the options when given; a value out of
// range is a UsageError naming the option.
void apply_gain_options(const Options& o, StrategyLimits& limits);

}  // namespace skyprobe::cli
