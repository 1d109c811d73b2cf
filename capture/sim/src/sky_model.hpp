// Internal: the per-instant sky evaluation shared by SkySnapshot, the fisheye renderer and the
// simulated camera's sensor loop. Single precision in the per-pixel path (radiances up to ~1e10
// are far from float's range; every exp() argument is bounded), double for setup.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "skyprobe/capture/simulator.hpp"

namespace skyprobe::sim {

struct Vec3f {
    float x, y, z;  // east, north, up
};
struct Rgbf {
    float r = 0.f, g = 0.f, b = 0.f;
};

inline std::uint64_t mix64(std::uint64_t z) {
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

struct PerezCoefficients {
    float a, b, c, d, e;
};

inline float perez_theta_term(const PerezCoefficients& p, float cos_theta) {
    return 1.f + p.a * std::exp(p.b / cos_theta);
}
inline float perez_gamma_term(const PerezCoefficients& p, float gamma, float cos_gamma) {
    return 1.f + p.c * std::exp(p.d * gamma) + p.e * cos_gamma * cos_gamma;
}

constexpr int kMaxOctaves = 7;

// A procedural fBm value-noise cloud layer on a horizontal plane at cloud height.
struct CloudLayer {
    bool enabled = false;
    float height_m = 1500.f;
    int octaves = 0;
    std::uint64_t seed = 0;
    float inv_wavelength_m[kMaxOctaves]{};
    float amplitude[kMaxOctaves]{};
    float amplitude_sum = 1.f;
    // Wind advection per octave, split into whole cells and a fraction so a day of wind keeps
    // full precision in float.
    std::int64_t cell_x[kMaxOctaves]{};
    std::int64_t cell_y[kMaxOctaves]{};
    float frac_x[kMaxOctaves]{};
    float frac_y[kMaxOctaves]{};
    float threshold = 1.f;  // noise value above which there is cloud
    float tau_min = 0.f;    // optical depth at the threshold
    float tau_max = 0.f;    // optical depth at density 1

    // Optical depth toward a direction (z > 0). footprint_rad is the pixel's angular size
    // (0 for a point query): octaves finer than the footprint are replaced by their mean.
    float optical_depth(const Vec3f& d, float footprint_rad) const;
    float density_noise(float x_m, float y_m, float footprint_m) const;
};

struct EnvMapData {
    int width = 0;
    int height = 0;
    std::vector<float> rgb;  // already multiplied by scale
    float rotate_deg = 0.f;
    Rgbf lookup(const Vec3f& d) const;
};

// Everything that depends on the instant, precomputed once per snapshot.
struct SkyKernel {
    SunPosition sun;
    Vec3f sun_dir{0, 0, 1};
    bool procedural = true;
    const EnvMapData* env = nullptr;

    // Clear sky (Perez for Y, x, y with Preetham's turbidity fits).
    PerezCoefficients perez_Y{}, perez_x{}, perez_y{};
    float zenith_Y = 0.f, zenith_x = 0.3127f, zenith_y = 0.329f;
    float inv_f0_Y = 1.f, inv_f0_x = 1.f, inv_f0_y = 1.f;
    float shape_weight = 1.f;  // 1 Perez distribution, 0 flat (night)
    // Sun disc and aureole.
    Rgbf sun_rgb{};           // mean disc radiance (after air mass)
    float sun_luminance = 0;  // its luminance
    float cos_sun_radius = 1.f;
    float sun_radius_rad = 0.f;
    float limb_u = 0.f;
    float limb_norm = 1.f;  // centre radiance / mean radiance
    float aureole_scale = 0.f;
    float aureole_falloff_rad = 0.05f;
    bool sun_visible = false;
    // Clouds.
    CloudLayer clouds;
    Rgbf cloud_diffuse_rgb{};  // E_h / pi-weighted diffuse illumination of cloud bases
    Rgbf sun_normal_rgb{};     // direct normal illuminance from the sun (per channel)
    float hg_g = 0.8f;
    // Ground/obstruction radiance for the horizon mask.
    Rgbf obstruction_rgb{};

    // Sky + aureole + clouds (no disc) toward d (d.z > 0); tau_out gets the cloud optical depth.
    Rgbf sky(const Vec3f& d, float footprint_rad, float* tau_out) const;
    // Limb-darkened disc radiance relative to the mean disc radiance (0 outside the disc).
    float disc_weight(const Vec3f& d) const;
    // Point radiance, disc included.
    Rgbf point(const Vec3f& d) const;
};

SkyKernel make_kernel(const SkyScene::Impl& scene, UtcTime t);

}  // namespace skyprobe::sim

namespace skyprobe {

struct SkyScene::Impl {
    SceneConfig config;
    double turbidity = 2.5;
    double coverage = 0.0;
    double tau_min = 0.0;
    double tau_max = 0.0;
    double cloud_height_m = 1500.0;
    double feature_size_m = 2000.0;
    float cloud_threshold = 1.f;
    std::shared_ptr<const sim::EnvMapData> env;
};

struct SkySnapshot::Impl {
    UtcTime time{};
    std::shared_ptr<const sim::EnvMapData> env;  // keeps kernel.env alive
    sim::SkyKernel kernel;
};

}  // namespace skyprobe

namespace skyprobe::sim {

// Pixel centre -> direction for the equidistant fisheye, the same convention as
// Calibration::direction_of_pixel (top = north_azimuth_deg, east to the left of north).
struct FisheyeMapper {
    float cx = 0, cy = 0, radius = 1, inv_radius = 1;
    float cos_north = 1, sin_north = 0;
    float footprint_rad = 0;  // angular size of one pixel (radial direction)

    explicit FisheyeMapper(const FisheyeGeometry& g);
    // Continuous image coordinates; false outside the image circle.
    bool direction(float px, float py, Vec3f& d, float& rho) const {
        const float dx = px - cx;
        const float dy = py - cy;
        const float r2 = dx * dx + dy * dy;
        if (r2 > radius * radius) return false;
        const float r = std::sqrt(r2);
        rho = r * inv_radius;
        const float theta = rho * 1.57079632679f;
        const float st = std::sin(theta);
        const float ct = std::cos(theta);
        float sphi = 0.f, cphi = 1.f;
        if (r > 0.f) {
            sphi = -dx / r;
            cphi = -dy / r;
        }
        const float saz = sphi * cos_north + cphi * sin_north;
        const float caz = cphi * cos_north - sphi * sin_north;
        d = {st * saz, st * caz, ct};
        return true;
    }
    // Image position of a direction above the horizon.
    bool pixel_of(const Vec3f& d, float& px, float& py) const;
};

struct HorizonMask {
    std::vector<float> min_elevation_deg;  // empty or 360
    float max_deg = -90.f;
    explicit HorizonMask(const std::vector<double>& mask);
    bool obstructed(const Vec3f& d) const {
        if (min_elevation_deg.empty()) return false;
        const float el = std::asin(std::fmin(1.f, d.z)) * 57.2957795f;
        if (el >= max_deg) return false;
        float az = std::atan2(d.x, d.y) * 57.2957795f;
        if (az < 0.f) az += 360.f;
        // Linear between whole degrees, wrapping at 360°, as Calibration::is_sky.
        int i0 = static_cast<int>(az);
        if (i0 > 359) i0 = 359;
        const int i1 = (i0 + 1) % 360;
        const float t = az - static_cast<float>(i0);
        const float min_el = (1.f - t) * min_elevation_deg[static_cast<std::size_t>(i0)] +
                             t * min_elevation_deg[static_cast<std::size_t>(i1)];
        return el < min_el;
    }
};

// Where the sun's disc may touch pixels: a box around its image position.
struct SunFootprint {
    bool active = false;
    float px = 0, py = 0, half_size_px = 0;
    static constexpr int kSubsamples = 8;  // per axis
};
SunFootprint sun_footprint(const SkyKernel& k, const FisheyeMapper& m);

// Radiance of one pixel: sky at its centre plus the disc averaged over its footprint.
inline Rgbf pixel_radiance(const SkyKernel& k, const FisheyeMapper& m, const HorizonMask& mask,
                           const SunFootprint& sun, int x, int y, const Vec3f& d) {
    if (mask.obstructed(d)) return k.obstruction_rgb;
    if (!k.procedural) return k.env->lookup(d);
    float tau = 0.f;
    Rgbf c = k.sky(d, m.footprint_rad, &tau);
    if (sun.active && std::fabs(static_cast<float>(x) + 0.5f - sun.px) < sun.half_size_px &&
        std::fabs(static_cast<float>(y) + 0.5f - sun.py) < sun.half_size_px) {
        constexpr int n = SunFootprint::kSubsamples;
        float acc = 0.f;
        for (int j = 0; j < n; ++j) {
            for (int i = 0; i < n; ++i) {
                Vec3f ds;
                float rho_s;
                const float sx = static_cast<float>(x) + (static_cast<float>(i) + 0.5f) / n;
                const float sy = static_cast<float>(y) + (static_cast<float>(j) + 0.5f) / n;
                if (m.direction(sx, sy, ds, rho_s)) acc += k.disc_weight(ds);
            }
        }
        const float w = acc / static_cast<float>(n * n) * std::exp(-tau);
        c.r += k.sun_rgb.r * w;
        c.g += k.sun_rgb.g * w;
        c.b += k.sun_rgb.b * w;
    }
    return c;
}


}  // namespace skyprobe::sim
