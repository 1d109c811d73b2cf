// A whole simulated day: every `interval_s` from midnight UTC, one probe per strategy while the
// sun is above -6 degrees (no probes at night), each strategy on its own camera and manual clock
// so `predictive` plans from its own previous probe.
#pragma once

#include <string>
#include <vector>

#include "skyprobe/bench/report.hpp"
#include "skyprobe/bench/run.hpp"

namespace skyprobe::bench {

struct DaySettings {
    std::string date;  // YYYY-MM-DD (UTC)
    double interval_s = 60.0;
    SceneConfig scene;  // site, weather, seed, wind
    std::vector<std::string> strategies{"fixed", "paper", "predictive"};
    double night_sun_elevation_deg = -6.0;
};

// Throws std::invalid_argument for a bad date or an interval outside [10 s, 1 day].
DaySummary run_day(const DaySettings& day, const RunSettings& settings);

}  // namespace skyprobe::bench
