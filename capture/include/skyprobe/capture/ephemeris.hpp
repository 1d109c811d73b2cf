// Where the sun is: IAU SOFA/ERFA routines (liberfa), not copied formulas.
#pragma once

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/base/clock.hpp"

namespace skyprobe {

struct Site {
    double latitude_deg = 0.0;   // north positive, [-90, 90]
    double longitude_deg = 0.0;  // east positive, [-180, 180]
    double elevation_m = 0.0;
};

struct SunPosition {
    double azimuth_deg = 0.0;    // from north through east, [0, 360)
    double elevation_deg = 0.0;  // topocentric, geometric (no refraction)
    double apparent_elevation_deg = 0.0;  // with standard atmospheric refraction
    double distance_au = 1.0;
    SkyDirection direction() const { return {azimuth_deg, elevation_deg}; }
};

// Throws std::invalid_argument for a latitude/longitude out of range.
SunPosition sun_position(const Site& site, UtcTime t);

// Relative optical air mass toward a zenith angle (Kasten & Young 1989; 1 at the zenith, about 38
// at the horizon), for the sun's apparent zenith angle. Defined up to 96.07°; beyond that the
// formula's base turns negative and the result is NaN.
double kasten_young_air_mass(double zenith_deg);

// The next time after `from` (within `horizon`) at which the sun's geometric elevation crosses
// `elevation_deg` going up (rising = true) or down; empty when it does not (polar day/night).
std::optional<UtcTime> next_sun_crossing(const Site& site, UtcTime from, double elevation_deg, bool rising,
                                         Duration horizon = std::chrono::hours(48));

}  // namespace skyprobe
