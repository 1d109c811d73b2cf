// The observing site on the command line of the commands that take a real camera's frames
// (`capture --camera gphoto2`, `merge`): --lat DEG --lon DEG [--elevation M]. The simulator's
// commands read the same three through their scene options.
#pragma once

#include <optional>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/base/options.hpp"

namespace skyprobe::cli {

// Empty when neither --lat nor --lon is given; either one without the other, or a value out of
// range, is a UsageError naming the option.
std::optional<Site> site_options(const Options& o);

}  // namespace skyprobe::cli
