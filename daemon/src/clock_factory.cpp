#include <spdlog/spdlog.h>

#include <algorithm>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {

UtcTime next_simulated_daylight(const DaemonConfig& config, UtcTime now) {
    // A sky worth looking at: the sun well clear of the horizon, and never before the schedule's
    // own threshold (so the first slot of the simulated clock is a capture, not a night's sleep).
    const double elevation_deg = std::max(kSimulatedDaylightElevation_deg, config.schedule.min_sun_elevation_deg);
    const Site& site = config.site.site;
    if (sun_position(site, now).elevation_deg >= elevation_deg) return now;
    if (const auto t = next_sun_crossing(site, now, elevation_deg, true)) return *t;
    // Polar night, or a sun that never climbs that far in the next two days: the schedule's own
    // threshold, and failing that the real time (the daemon then sleeps as on a real site).
    if (const auto t = next_sun_crossing(site, now, config.schedule.min_sun_elevation_deg, true)) return *t;
    return now;
}

std::unique_ptr<Clock> make_configured_clock(const DaemonConfig& config) {
    // Real cameras always run in real time: validate_config refuses clock.speed/start with them.
    // An invalid config gets the system clock; the service refuses the config itself.
    if (!config.camera.simulated() || !validate_config(config).empty()) return make_system_clock();
    const UtcTime now = make_system_clock()->now();
    // The simulator without a clock.start runs from the site's next daylight, so a first run at
    // any hour shows a sky within a minute instead of a night's sleep.
    const UtcTime start = config.clock.start.value_or(next_simulated_daylight(config, now));
    if (config.clock.speed == 1.0 && start == now) return make_system_clock();
    return make_accelerated_clock(start, config.clock.speed);
}

}  // namespace skyprobe::daemon
