// The bench's scenes: each a simulated sky at a chosen instant, found with the ephemeris (a sun
// elevation on a date) and, for clouds, a seed that puts the sun in the clear or behind a cloud.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/simulator.hpp"

namespace skyprobe::bench {

struct BenchScene {
    std::string name;
    SceneConfig config;
    UtcTime time{};  // when the (final) probe starts
    std::string note;
};

struct SceneSetup {
    Site site{33.98, -118.44, 10.0};  // Marina del Rey, where the paper's rig stood
    std::string date = "2026-06-21";  // a long day with a high noon sun
    std::optional<EnvironmentMapSource> env_map;
};

// Every scene name, in table order.
const std::vector<std::string>& all_scene_names();
// The quick (CI) subset.
const std::vector<std::string>& quick_scene_names();

// Builds the named scenes (the env-map scene only when setup.env_map is set; naming it without a
// map is an error). Throws std::invalid_argument naming an unknown scene and listing the known ones.
std::vector<BenchScene> make_scenes(const std::vector<std::string>& names, const SceneSetup& setup);

// The first instant of `date` (UTC) at which the sun crosses `elevation_deg` going up (rising)
// or down; throws std::invalid_argument when it does not that day (polar day or night).
UtcTime sun_crossing_on(const Site& site, const std::string& date, double elevation_deg, bool rising);
// Midnight UTC of an ISO date "YYYY-MM-DD"; throws std::invalid_argument naming the text.
UtcTime parse_date(const std::string& date);

}  // namespace skyprobe::bench
