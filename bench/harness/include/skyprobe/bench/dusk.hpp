// The dusk sweep (`skyprobe bench --dusk`): one probe per strategy with the sun from +6° down to
// −8° in 1° steps on a clear and an overcast evening, each scored against the simulator's truth,
// with what the daemon would do with it (archive it, or skip it as sky_unmeasurable), and a
// daytime probe of the same sky as the reference for its error.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/bench/run.hpp"
#include "skyprobe/bench/scenes.hpp"

namespace skyprobe::bench {

struct DuskSettings {
    std::vector<std::string> weathers{"clear", "overcast"};
    std::vector<std::string> strategies{"paper", "predictive"};
    double highest_deg = 6.0;
    double lowest_deg = -8.0;
    double step_deg = 1.0;
    double daytime_reference_deg = 30.0;  // the daytime row each weather's errors are compared with
    double min_valid_sky_fraction = 0.5;  // the daemon's default archive rule
};

struct DuskRow {
    std::string weather;
    std::string strategy;
    double sun_elevation_deg = 0.0;
    bool daytime_reference = false;
    int frames = 0;
    int max_iso = 0;
    double longest_exposure_s = 0.0;
    double valid_sky_fraction = 0.0;    // the probe's own validity channel (hdr::measure_sky)
    std::optional<double> sky_rel_rms;  // against the truth; empty without a valid sky sample
    double zenith_cd_m2 = 0.0;
    bool archived = false;  // valid_sky_fraction at or above min_valid_sky_fraction
    std::vector<std::string> flags;
};

// Throws std::invalid_argument for an unknown weather or strategy, or a step that is not positive.
std::vector<DuskRow> run_dusk(const DuskSettings& dusk, const SceneSetup& setup, const RunSettings& settings);
std::string markdown_table(const std::vector<DuskRow>& rows);
nlohmann::json to_json(const std::vector<DuskRow>& rows);

}  // namespace skyprobe::bench
