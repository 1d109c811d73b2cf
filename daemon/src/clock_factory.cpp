#include <spdlog/spdlog.h>

#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {

std::unique_ptr<Clock> make_configured_clock(const DaemonConfig& config) {
    // Real cameras always run in real time: validate_config refuses clock.speed/start with them.
    const bool accelerated = config.camera.simulated() && (config.clock.speed != 1.0 || config.clock.start);
    if (!accelerated) return make_system_clock();
    const auto system = make_system_clock();
    const UtcTime start = config.clock.start.value_or(system->now());
    return make_accelerated_clock(start, config.clock.speed);
}

}  // namespace skyprobe::daemon
