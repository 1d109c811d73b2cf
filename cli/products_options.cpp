#include "products_options.hpp"

#include "skyprobe/capture/calibration.hpp"

namespace skyprobe::cli {

ProbeGeometry probe_geometry_for(const Probe& probe, const std::optional<std::string>& calibration_file) {
    if (!calibration_file) return ProbeGeometry::of(probe);
    return ProbeGeometry::of(probe, load_calibration(*calibration_file));
}

}  // namespace skyprobe::cli
