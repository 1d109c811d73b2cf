// The products commands' shared option: the geometry tables from --calibration FILE, or from the
// probe's own fisheye without it.
#pragma once

#include <optional>
#include <string>

#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/probe_geometry.hpp"

namespace skyprobe::cli {

ProbeGeometry probe_geometry_for(const Probe& probe, const std::optional<std::string>& calibration_file);

}  // namespace skyprobe::cli
