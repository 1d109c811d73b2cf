// The simulated scene's command-line options, shared by the subcommands that drive the simulator
// (`simulate`, `capture --camera sim`), so both accept exactly the same spelling and ranges:
//   --lat DEG --lon DEG [--elevation M] --time ISO8601 [--scene clear|hazy|scattered|broken|overcast]
//   [--seed N] [--env-map FILE.exr --env-rotate DEG --env-scale X] [--width W --height H]
//   [--turbidity T] [--wind-east M/S --wind-north M/S] [--sun-luminance CD_M2] [--timing paper|modern]
//   [--noise-free]
#pragma once

#include <set>
#include <string>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/base/options.hpp"

namespace skyprobe::cli {

struct SceneOptions {
    SceneConfig scene;
    SimRigConfig rig;
    UtcTime time{};  // --time: when the first exposure starts
};

// The option names parse_scene_options reads, to merge into a command's Options declaration.
std::set<std::string> scene_valued_options();
std::set<std::string> scene_flag_options();
// Throws UsageError (or std::invalid_argument from the parsers it uses) naming the option.
SceneOptions parse_scene_options(const Options& o);
// The lines above, for a command's --help.
const char* scene_options_usage();

}  // namespace skyprobe::cli
