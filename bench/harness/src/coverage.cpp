#include "skyprobe/bench/coverage.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace skyprobe::bench {

std::vector<ExposureSettings> coverage_ladder(const CameraCapabilities& caps, const StrategyLimits& limits) {
    if (caps.shutter_speeds_s.empty() || caps.f_numbers.empty()) {
        throw std::invalid_argument("coverage_ladder: the camera lists no shutter speeds or no apertures");
    }
    const double wide = snap_f_number(caps, limits.wide_f_number).value;
    const double narrow = snap_f_number(caps, limits.narrow_f_number).value;
    const int base_iso = nearest_listed_iso(caps.isos, limits.iso);
    const int top_iso = limits.max_iso > base_iso ? highest_listed_iso(caps.isos, base_iso, limits.max_iso) : base_iso;
    // A listed shutter "at" a limit: the lists hold rounded values (1/30 for 0.0333...).
    auto within = [](double t, double limit) { return t <= limit * (1.0 + 1e-6); };
    std::vector<ExposureSettings> ladder;
    for (const double t : caps.shutter_speeds_s) {
        if (!within(limits.shortest_wide_shutter_s, t)) {
            ladder.push_back({narrow, t, base_iso});
        } else if (within(t, limits.max_exposure_s)) {
            ladder.push_back({wide, t, base_iso});
        }
    }
    double reached = 0.0;
    for (const auto& s : ladder) reached = std::max(reached, exposure_factor(s));
    for (const int iso : caps.isos) {
        if (iso <= base_iso || iso > top_iso) continue;
        for (const double t : caps.shutter_speeds_s) {
            const ExposureSettings s{wide, t, iso};
            if (within(limits.shortest_wide_shutter_s, t) && within(t, limits.max_exposure_s) &&
                exposure_factor(s) > reached * (1.0 + 1e-9)) {
                ladder.push_back(s);
            }
        }
    }
    if (limits.long_exposure_cap_s > limits.max_exposure_s) {
        for (const double t : caps.shutter_speeds_s) {
            if (!within(t, limits.max_exposure_s) && within(t, limits.long_exposure_cap_s)) {
                ladder.push_back({wide, t, top_iso});
            }
        }
    }
    std::stable_sort(ladder.begin(), ladder.end(), [](const ExposureSettings& a, const ExposureSettings& b) {
        return exposure_factor(a) < exposure_factor(b);
    });
    return ladder;
}

std::vector<int> fewest_stabbing_points(std::vector<std::pair<int, int>> intervals) {
    for (const auto& [first, last] : intervals) {
        if (first > last) {
            throw std::invalid_argument("fewest_stabbing_points: interval [" + std::to_string(first) + ", " +
                                        std::to_string(last) + "] is empty");
        }
    }
    std::sort(intervals.begin(), intervals.end(), [](const auto& a, const auto& b) {
        return a.second < b.second || (a.second == b.second && a.first < b.first);
    });
    std::vector<int> points;
    for (const auto& [first, last] : intervals) {
        if (points.empty() || first > points.back()) points.push_back(last);
    }
    return points;
}

CoverageBound coverage_bound(const std::vector<float>& radiance, const Calibration& calibration,
                             const std::vector<ExposureSettings>& ladder, const ExposureThresholds& thresholds,
                             int white_level_dn) {
    const int w = calibration.width_px;
    const int h = calibration.height_px;
    if (radiance.size() != static_cast<std::size_t>(w) * static_cast<std::size_t>(h)) {
        throw std::invalid_argument("coverage_bound: the radiance is not the calibration's frame size");
    }
    const ExposureThresholds th = thresholds.scaled_to(white_level_dn);
    const SkyMask mask(calibration, w, h);
    const auto n = static_cast<int>(ladder.size());
    std::vector<double> factors(ladder.size());
    for (std::size_t k = 0; k < ladder.size(); ++k) factors[k] = exposure_factor(ladder[k]);
    // Intervals seen, as an n x n table: the pixels' intervals are few distinct ones.
    std::vector<char> seen(static_cast<std::size_t>(n) * static_cast<std::size_t>(n), 0);
    CoverageBound bound;
    std::vector<double> vignetting(ladder.size());
    for (const auto& span : mask.spans()) {
        for (int x = span.x_begin; x < span.x_end; ++x) {
            ++bound.sky_pixels;
            const double l =
                radiance[static_cast<std::size_t>(span.y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)];
            const double rho = std::min(1.0, std::hypot(x + 0.5 - calibration.fisheye.center_x_px,
                                                        span.y + 0.5 - calibration.fisheye.center_y_px) /
                                                 calibration.fisheye.radius_px);
            int first = -1, last = -1;
            for (int k = 0; k < n; ++k) {
                const auto ku = static_cast<std::size_t>(k);
                if (k == 0 || ladder[ku].f_number != ladder[ku - 1].f_number) {
                    vignetting[ku] = calibration.vignetting_at(ladder[ku].f_number, rho);
                } else {
                    vignetting[ku] = vignetting[ku - 1];
                }
                const double dn = l * factors[ku] * vignetting[ku];
                if (dn >= th.underexposed_dn && dn < th.saturated_dn) {
                    if (first < 0) first = k;
                    last = k;
                }
            }
            if (first < 0) {
                ++bound.uncoverable_pixels;
                continue;
            }
            seen[static_cast<std::size_t>(first) * static_cast<std::size_t>(n) + static_cast<std::size_t>(last)] = 1;
        }
    }
    std::vector<std::pair<int, int>> intervals;
    for (int a = 0; a < n; ++a) {
        for (int b = a; b < n; ++b) {
            if (seen[static_cast<std::size_t>(a) * static_cast<std::size_t>(n) + static_cast<std::size_t>(b)]) {
                intervals.emplace_back(a, b);
            }
        }
    }
    for (const int k : fewest_stabbing_points(std::move(intervals))) {
        bound.chosen.push_back(ladder[static_cast<std::size_t>(k)]);
    }
    bound.frames = static_cast<int>(bound.chosen.size());
    return bound;
}

CoverageBound coverage_bound_at(const SimulatedCamera& camera, UtcTime t, const StrategyLimits& limits) {
    return coverage_bound(camera.render_raw_radiance(t), camera.true_calibration(),
                          coverage_ladder(camera.capabilities(), limits), limits.thresholds,
                          camera.rig().sensor.white_level_dn);
}

}  // namespace skyprobe::bench
