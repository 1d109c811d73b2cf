// The coverage bound: the fewest frames that give every sky pixel (the sun's included) at least one
// sample inside the valid window [underexposed_dn, saturated_dn), computed from the simulator's truth.
// A strategy's frames beyond it are what it spends on finding the exposure, on headroom or on noise.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace skyprobe::bench {

// The settings a strategy may shoot, ascending in exposure factor: the narrow aperture below
// limits.shortest_wide_shutter_s, the wide one from there up to max_exposure_s (the camera's listed
// shutter speeds, apertures snapped to its list) at the base ISO; then, beyond that, the wide aperture
// at each listed ISO up to max_iso, and at the highest of them shutters up to long_exposure_cap_s.
std::vector<ExposureSettings> coverage_ladder(const CameraCapabilities& caps, const StrategyLimits& limits);

// The fewest points that stab every closed interval [first, last] of ladder indices (first <= last):
// by right end, a point at the right end of each interval not yet stabbed (optimal for intervals).
// Returns the chosen indices, ascending. Throws std::invalid_argument for an interval with first > last.
std::vector<int> fewest_stabbing_points(std::vector<std::pair<int, int>> intervals);

struct CoverageBound {
    int frames = 0;                        // the fewest frames covering every coverable sky pixel
    std::vector<ExposureSettings> chosen;  // one such set, ascending in exposure factor
    std::uint64_t sky_pixels = 0;
    // Sky pixels no listed setting samples validly (a sun beyond the shortest frame, a sky too
    // dark for the longest): outside the bound, which cannot cover them either.
    std::uint64_t uncoverable_pixels = 0;
};

// `radiance`: DN above black per unit exposure factor at each site, vignetting excluded
// (SimulatedCamera::render_raw_radiance), row-major over the calibration's frame. A site is valid in
// a setting when radiance · exposure_factor · V_N(ρ) lies in [underexposed_dn, saturated_dn) of the
// thresholds scaled to `white_level_dn`. A pixel's valid settings are taken as the interval from its
// first to its last valid one along the ladder (they are one interval on each aperture's part of
// the ladder; across the aperture change the hull can only lower the bound).
CoverageBound coverage_bound(const std::vector<float>& radiance, const Calibration& calibration,
                             const std::vector<ExposureSettings>& ladder, const ExposureThresholds& thresholds,
                             int white_level_dn);

// The bound of the scene `camera` shows at `t`, for its capabilities and `limits`.
CoverageBound coverage_bound_at(const SimulatedCamera& camera, UtcTime t, const StrategyLimits& limits);

}  // namespace skyprobe::bench
