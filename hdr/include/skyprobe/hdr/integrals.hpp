// Integrals over a probe (illuminance, sun energy, the sun as a directional light). Sums are compensated (Neumaier) in
// double.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <optional>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

// Neumaier's compensated summation: the error stays O(eps) of the sum, not O(n·eps).
class NeumaierSum {
public:
    void add(double v) {
        const double t = sum_ + v;
        compensation_ += std::abs(sum_) >= std::abs(v) ? (sum_ - t) + v : (v - t) + sum_;
        sum_ = t;
    }
    void add(const NeumaierSum& other) {
        add(other.sum_);
        add(other.compensation_);
    }
    double value() const { return sum_ + compensation_; }

private:
    double sum_ = 0.0;
    double compensation_ = 0.0;
};

struct ProbeIntegral {
    Rgb rgb_sr{0.0, 0.0, 0.0};    // ∫ RGB dΩ (or ∫ RGB cosθ dΩ), cd·sr/m² per channel
    double luminance_lx = 0.0;    // the same for luminance: cd·sr/m² = lux
    double solid_angle_sr = 0.0;  // of the pixels integrated
    std::uint64_t pixels = 0;
    bool lower_bound = false;  // a pixel integrated was saturated in every frame
};

// Probe pixel (i, j) to a unit vector (x east, y north, z up), the probe's own fisheye geometry;
// empty outside its image circle.
std::optional<std::array<double, 3>> probe_pixel_direction(const Probe& probe, int i, int j);
// The same for any point of the image, in pixel coordinates (pixel (i, j)'s centre is (i + 0.5, j + 0.5)).
std::optional<std::array<double, 3>> probe_point_direction(const Probe& probe, double x_px, double y_px);
// Solid angle of a probe pixel at normalised radius rho: Calibration::pixel_solid_angle_sr scaled by
// the probe's pixel size (a half-size probe pixel covers four sensor pixels).
double probe_pixel_solid_angle_sr(const Probe& probe, const Calibration& calibration, double rho);

// Global horizontal illuminance: ∫ L cosθ dΩ over the probe's pixels inside the image circle (lux).
ProbeIntegral global_horizontal_illuminance(const Probe& probe, const Calibration& calibration);
// ∫ L dΩ over pixels whose centre lies within half_angle_deg of `centre` (lux at normal incidence).
ProbeIntegral integrate_cone(const Probe& probe, const Calibration& calibration, const SkyDirection& centre,
                             double half_angle_deg);
// The sun's energy: its disc (0.265° radius) plus `circumsolar_deg` around it.
ProbeIntegral sun_energy(const Probe& probe, const Calibration& calibration, const SkyDirection& sun,
                         double circumsolar_deg = 5.0);

// The paper's section 5: pixels above a luminance threshold become one directional light placed at
// their energy-weighted centroid direction, carrying their total energy.
struct DirectionalLight {
    SkyDirection direction;
    ProbeIntegral energy;  // over the pixels above the threshold
    bool found() const { return energy.pixels > 0; }
};
DirectionalLight directional_sun(const Probe& probe, const Calibration& calibration, double threshold_cd_m2);

}  // namespace skyprobe
