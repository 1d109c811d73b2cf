#include "skyprobe/hdr/integrals.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "skyprobe/base/parallel_rows.hpp"
#include "skyprobe/hdr/solar_disc.hpp"

namespace skyprobe {

namespace {

struct Accum {
    std::array<NeumaierSum, 3> rgb;
    NeumaierSum luminance;
    NeumaierSum solid_angle;
    NeumaierSum vx, vy, vz;  // energy-weighted direction (directional_sun)
    std::uint64_t pixels = 0;
    bool lower_bound = false;

    void add(const Accum& o) {
        for (std::size_t c = 0; c < 3; ++c) {
            rgb[c].add(o.rgb[c]);
        }
        luminance.add(o.luminance);
        solid_angle.add(o.solid_angle);
        vx.add(o.vx);
        vy.add(o.vy);
        vz.add(o.vz);
        pixels += o.pixels;
        lower_bound = lower_bound || o.lower_bound;
    }
    ProbeIntegral result() const {
        ProbeIntegral r;
        for (std::size_t c = 0; c < 3; ++c) {
            r.rgb_sr[c] = rgb[c].value();
        }
        r.luminance_lx = luminance.value();
        r.solid_angle_sr = solid_angle.value();
        r.pixels = pixels;
        r.lower_bound = lower_bound;
        return r;
    }
};

void check_probe(const Probe& p, const char* what) {
    const std::size_t n = static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px);
    if (p.width_px <= 0 || p.height_px <= 0 || p.rgb_cd_m2.size() != 3 * n || p.validity.size() != n ||
        !(p.fisheye.radius_px > 0.0)) {
        throw std::invalid_argument(std::string(what) + ": the probe is empty, inconsistent or has no fisheye radius");
    }
}

// Calls fn(i, j, unit_vector, solid_angle, rgb pointer, validity) for every probe pixel inside the
// circle, on two row bands, and combines the bands' compensated sums.
template <class Fn>
Accum for_each_pixel(const Probe& p, const Calibration& cal, Fn&& fn) {
    Accum bands[2];
    auto run = [&](int row_begin, int row_end, Accum& acc) {
        for (int j = row_begin; j < row_end; ++j) {
            for (int i = 0; i < p.width_px; ++i) {
                const std::size_t o =
                    static_cast<std::size_t>(j) * static_cast<std::size_t>(p.width_px) + static_cast<std::size_t>(i);
                const auto v = static_cast<Validity>(p.validity[o]);
                if (v == Validity::outside_image) {
                    continue;
                }
                const double dx = i + 0.5 - p.fisheye.center_x_px;
                const double dy = j + 0.5 - p.fisheye.center_y_px;
                const double rho = std::hypot(dx, dy) / p.fisheye.radius_px;
                if (rho > 1.0) {
                    continue;
                }
                const auto dir = probe_pixel_direction(p, i, j);
                fn(acc, *dir, probe_pixel_solid_angle_sr(p, cal, rho), &p.rgb_cd_m2[3 * o], v);
            }
        }
    };
    parallel_row_bands(p.height_px, 2, [&](int row_begin, int row_end, int band) { run(row_begin, row_end, bands[band]); });
    bands[0].add(bands[1]);
    return bands[0];
}

void add_weighted(Accum& acc, const float* rgb, const Rgb& lw, double weight_sr, double solid_angle, Validity v) {
    double lum = 0.0;
    for (std::size_t c = 0; c < 3; ++c) {
        acc.rgb[c].add(static_cast<double>(rgb[c]) * weight_sr);
        lum += lw[c] * static_cast<double>(rgb[c]);
    }
    acc.luminance.add(lum * weight_sr);
    acc.solid_angle.add(solid_angle);
    ++acc.pixels;
    acc.lower_bound = acc.lower_bound || v == Validity::saturated_all;
}

double luminance_of(const float* rgb, const Rgb& lw) {
    return lw[0] * static_cast<double>(rgb[0]) + lw[1] * static_cast<double>(rgb[1]) +
           lw[2] * static_cast<double>(rgb[2]);
}

}  // namespace

std::optional<std::array<double, 3>> probe_point_direction(const Probe& probe, double x_px, double y_px) {
    const double dx = x_px - probe.fisheye.center_x_px;
    const double dy = y_px - probe.fisheye.center_y_px;
    const double r = std::hypot(dx, dy);
    if (!(r <= probe.fisheye.radius_px)) {
        return std::nullopt;
    }
    if (r == 0.0) {
        return std::array<double, 3>{0.0, 0.0, 1.0};
    }
    // Equidistant; image top is north_azimuth_deg and east is to the left (looking up): the relative
    // azimuth a has sin a = -dx/r, cos a = -dy/r, as in Calibration::direction_of_pixel.
    const double theta = std::numbers::pi / 2.0 * r / probe.fisheye.radius_px;
    const double sin_a = -dx / r;
    const double cos_a = -dy / r;
    const double n = probe.fisheye.north_azimuth_deg * std::numbers::pi / 180.0;
    const double sin_az = sin_a * std::cos(n) + cos_a * std::sin(n);
    const double cos_az = cos_a * std::cos(n) - sin_a * std::sin(n);
    const double st = std::sin(theta);
    return std::array<double, 3>{st * sin_az, st * cos_az, std::cos(theta)};
}

std::optional<std::array<double, 3>> probe_pixel_direction(const Probe& probe, int i, int j) {
    return probe_point_direction(probe, i + 0.5, j + 0.5);
}

double probe_pixel_solid_angle_sr(const Probe& probe, const Calibration& calibration, double rho) {
    const double scale = calibration.fisheye.radius_px / probe.fisheye.radius_px;
    return calibration.pixel_solid_angle_sr(rho) * scale * scale;
}

ProbeIntegral global_horizontal_illuminance(const Probe& probe, const Calibration& calibration) {
    check_probe(probe, "global_horizontal_illuminance");
    const Rgb lw = probe.luminance_weights;
    return for_each_pixel(probe, calibration,
                          [&](Accum& acc, const std::array<double, 3>& dir, double omega, const float* rgb,
                              Validity v) { add_weighted(acc, rgb, lw, dir[2] * omega, omega, v); })
        .result();
}

ProbeIntegral integrate_cone(const Probe& probe, const Calibration& calibration, const SkyDirection& centre,
                             double half_angle_deg) {
    check_probe(probe, "integrate_cone");
    if (!(half_angle_deg > 0.0) || half_angle_deg > 180.0) {
        throw std::invalid_argument("integrate_cone: half_angle_deg must be in (0, 180], got " +
                                    std::to_string(half_angle_deg));
    }
    const auto c = to_unit_vector(centre);
    const double cos_limit = std::cos(half_angle_deg * std::numbers::pi / 180.0);
    const Rgb lw = probe.luminance_weights;
    return for_each_pixel(
               probe, calibration,
               [&](Accum& acc, const std::array<double, 3>& dir, double omega, const float* rgb, Validity v) {
                   if (dir[0] * c[0] + dir[1] * c[1] + dir[2] * c[2] >= cos_limit) {
                       add_weighted(acc, rgb, lw, omega, omega, v);
                   }
               })
        .result();
}

ProbeIntegral sun_energy(const Probe& probe, const Calibration& calibration, const SkyDirection& sun,
                         double circumsolar_deg) {
    return integrate_cone(probe, calibration, sun, kSunDiscRadiusDeg + circumsolar_deg);
}

DirectionalLight directional_sun(const Probe& probe, const Calibration& calibration, double threshold_cd_m2) {
    check_probe(probe, "directional_sun");
    const Rgb lw = probe.luminance_weights;
    const Accum acc =
        for_each_pixel(probe, calibration,
                       [&](Accum& a, const std::array<double, 3>& dir, double omega, const float* rgb, Validity v) {
                           const double lum = luminance_of(rgb, lw);
                           if (lum > threshold_cd_m2) {
                               add_weighted(a, rgb, lw, omega, omega, v);
                               const double e = lum * omega;
                               a.vx.add(dir[0] * e);
                               a.vy.add(dir[1] * e);
                               a.vz.add(dir[2] * e);
                           }
                       });
    DirectionalLight light;
    light.energy = acc.result();
    if (light.energy.pixels > 0) {
        light.direction = from_unit_vector({acc.vx.value(), acc.vy.value(), acc.vz.value()});
    }
    return light;
}

}  // namespace skyprobe
