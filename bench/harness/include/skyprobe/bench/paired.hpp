// Two strategies of a simulated day compared probe by probe: each probe's error minus the
// baseline's at the same slot. A day's errors are heavy-tailed (a cloud's edge crossing the sun
// during one probe's frames costs tens of percent), so a difference of means says little without
// its spread; the paired difference cancels what the slot's scene does to both.
#pragma once

#include <string>
#include <vector>

#include "skyprobe/bench/report.hpp"

namespace skyprobe::bench {

// One error's differences (strategy − baseline) over the slots where both have it.
struct PairedDifference {
    int pairs = 0;
    double mean = 0.0;
    // Half the 95% interval of the mean: 1.96 standard errors of the differences (normal
    // approximation; 0 for fewer than two pairs, where there is no spread to measure).
    double half_interval_95 = 0.0;
    int lower = 0;  // the slots where the strategy's error is below the baseline's
};

struct PairedComparison {
    std::string strategy;
    std::string baseline;
    PairedDifference sky_rel_rms;
    PairedDifference sun_energy_err;
    PairedDifference ghi_err;
};

// Every strategy of `day.rows` after the first against the first, paired by slot. Empty with fewer
// than two strategies.
std::vector<PairedComparison> paired_comparisons(const DaySummary& day);

}  // namespace skyprobe::bench
