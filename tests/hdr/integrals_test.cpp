#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "hdr/synthetic.hpp"
#include "skyprobe/hdr/integrals.hpp"
#include "skyprobe/hdr/planning_summary.hpp"

namespace skyprobe {
namespace {

Calibration full_calibration(int w, int h) {
    Calibration c = test::synthetic_calibration(w, h);
    c.fisheye.north_azimuth_deg = 20.0;
    return c;
}

// A full-size probe of the calibration's geometry, filled by fn(direction) inside the circle.
template <class Fn>
Probe probe_of(const Calibration& c, Fn&& fn) {
    Probe p;
    p.width_px = c.width_px;
    p.height_px = c.height_px;
    p.fisheye = c.fisheye;
    const std::size_t n = static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px);
    p.rgb_cd_m2.assign(3 * n, 0.0f);
    p.validity.assign(n, static_cast<std::uint8_t>(Validity::outside_image));
    for (int j = 0; j < c.height_px; ++j) {
        for (int i = 0; i < c.width_px; ++i) {
            const auto d = c.direction_of_pixel(i, j);
            if (!d) {
                continue;
            }
            const std::size_t o = static_cast<std::size_t>(j) * static_cast<std::size_t>(c.width_px) +
                                  static_cast<std::size_t>(i);
            const float v = fn(*d);
            p.rgb_cd_m2[3 * o] = p.rgb_cd_m2[3 * o + 1] = p.rgb_cd_m2[3 * o + 2] = v;
            p.validity[o] = 0;
        }
    }
    return p;
}

TEST(Integrals, ProbeDirectionsAgreeWithTheCalibration) {
    const auto c = full_calibration(200, 160);
    const Probe p = probe_of(c, [](const SkyDirection&) { return 1.0f; });
    for (int j = 0; j < 160; j += 7) {
        for (int i = 0; i < 200; i += 5) {
            const auto a = c.direction_of_pixel(i, j);
            const auto b = probe_pixel_direction(p, i, j);
            ASSERT_EQ(a.has_value(), b.has_value());
            if (a) {
                EXPECT_LT(angular_distance_deg(*a, from_unit_vector(*b)), 1e-9);
            }
        }
    }
}

TEST(Integrals, UniformSkyGivesPiTimesLuminanceAndConeSolidAngles) {
    const auto c = full_calibration(1200, 1000);
    const Probe p = probe_of(c, [](const SkyDirection&) { return 1000.0f; });
    const ProbeIntegral ghi = global_horizontal_illuminance(p, c);
    EXPECT_NEAR(ghi.luminance_lx / (std::numbers::pi * 1000.0), 1.0, 2e-3);
    EXPECT_NEAR(ghi.solid_angle_sr / (2.0 * std::numbers::pi), 1.0, 3e-3);
    EXPECT_FALSE(ghi.lower_bound);
    const ProbeIntegral cone = integrate_cone(p, c, {75.0, 50.0}, 10.0);
    const double omega = 2.0 * std::numbers::pi * (1.0 - std::cos(10.0 * std::numbers::pi / 180.0));
    EXPECT_NEAR(cone.solid_angle_sr / omega, 1.0, 5e-3);
    EXPECT_NEAR(cone.luminance_lx / (1000.0 * omega), 1.0, 5e-3);
    EXPECT_THROW(integrate_cone(p, c, {0, 90}, 0.0), std::invalid_argument);
}

TEST(Integrals, SunEnergyAndDirectionalLightFindTheSun) {
    const auto c = full_calibration(1200, 1000);
    const SkyDirection sun{135.0, 40.0};
    const double sun_radiance = 1.6e9;
    const Probe p = probe_of(c, [&](const SkyDirection& d) {
        return angular_distance_deg(d, sun) <= 0.9 ? static_cast<float>(sun_radiance) : 5000.0f;
    });
    const ProbeIntegral e = sun_energy(p, c, sun);
    const DirectionalLight light = directional_sun(p, c, 1e6);
    ASSERT_TRUE(light.found());
    EXPECT_LT(angular_distance_deg(light.direction, sun), 0.05);
    // The light carries exactly the above-threshold pixels; the 5° cone adds a little sky.
    EXPECT_NEAR(light.energy.luminance_lx, sun_radiance * light.energy.solid_angle_sr,
                1e-9 * light.energy.luminance_lx);
    EXPECT_GT(e.luminance_lx, light.energy.luminance_lx);
    const double sky_part = 5000.0 * (e.solid_angle_sr - light.energy.solid_angle_sr);
    EXPECT_NEAR(e.luminance_lx, light.energy.luminance_lx + sky_part, 1e-9 * e.luminance_lx);
    EXPECT_FALSE(directional_sun(p, c, 1e10).found());
}

// 21 MP full-size probe over 1e-4 .. 1e10: the compensated double sums agree with long double.
TEST(Integrals, TwentyOneMegapixelIntegralsMatchALongDoubleReference) {
    const auto c = full_calibration(5616, 3744);
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(std::log(1e-4), std::log(1e10));
    Probe p;
    p.width_px = c.width_px;
    p.height_px = c.height_px;
    p.fisheye = c.fisheye;
    const std::size_t n = static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px);
    p.rgb_cd_m2.resize(3 * n);
    for (std::size_t i = 0; i < n; ++i) {
        const double v = std::exp(u(rng));
        p.rgb_cd_m2[3 * i] = static_cast<float>(v);
        p.rgb_cd_m2[3 * i + 1] = static_cast<float>(v * 0.7);
        p.rgb_cd_m2[3 * i + 2] = static_cast<float>(v * 1.3);
    }
    p.validity.assign(n, 0);
    p.validity[static_cast<std::size_t>(1872 * 5616 + 2808)] = static_cast<std::uint8_t>(Validity::saturated_all);

    const SkyDirection sun{200.0, 35.0};
    const auto sun_v = to_unit_vector(sun);
    const double cos_cone = std::cos((0.265 + 5.0) * std::numbers::pi / 180.0);
    // Per-pixel terms from an independent derivation in double; the sums in long double.
    long double ghi_ref = 0.0L, cone_ref = 0.0L;
    const double half_pi = std::numbers::pi / 2.0;
    const double north = 20.0 * std::numbers::pi / 180.0;
    const double pix = half_pi / c.fisheye.radius_px;
    for (int j = 0; j < c.height_px; ++j) {
        for (int i = 0; i < c.width_px; ++i) {
            const double dx = i + 0.5 - c.fisheye.center_x_px;
            const double dy = j + 0.5 - c.fisheye.center_y_px;
            const double r = std::sqrt(dx * dx + dy * dy);
            if (r > c.fisheye.radius_px) {
                continue;
            }
            const double theta = half_pi * r / c.fisheye.radius_px;
            const double sin_t = std::sin(theta);
            const double cos_t = std::cos(theta);
            const double omega = pix * pix * (theta == 0.0 ? 1.0 : sin_t / theta);
            const std::size_t o = static_cast<std::size_t>(j) * static_cast<std::size_t>(c.width_px) +
                                  static_cast<std::size_t>(i);
            const long double lum = 0.2126L * p.rgb_cd_m2[3 * o] + 0.7152L * p.rgb_cd_m2[3 * o + 1] +
                                    0.0722L * p.rgb_cd_m2[3 * o + 2];
            ghi_ref += lum * static_cast<long double>(cos_t * omega);
            if (r > 0.0) {
                const double sa = -dx / r, ca = -dy / r;
                const double saz = sa * std::cos(north) + ca * std::sin(north);
                const double caz = ca * std::cos(north) - sa * std::sin(north);
                const double dot = sin_t * (saz * sun_v[0] + caz * sun_v[1]) + cos_t * sun_v[2];
                if (dot >= cos_cone) {
                    cone_ref += lum * static_cast<long double>(omega);
                }
            }
        }
    }
    const ProbeIntegral ghi = global_horizontal_illuminance(p, c);
    const ProbeIntegral cone = sun_energy(p, c, sun);
    EXPECT_NEAR(ghi.luminance_lx / static_cast<double>(ghi_ref), 1.0, 1e-9);
    EXPECT_NEAR(cone.luminance_lx / static_cast<double>(cone_ref), 1.0, 1e-9);
    EXPECT_TRUE(ghi.lower_bound);
    EXPECT_GT(cone.pixels, 10000u);
}

TEST(Integrals, PlanningSummaryIsRawReferredWithPercentilesAndPeak) {
    const auto c = test::synthetic_calibration(200, 160);
    MergedMosaic m;
    m.width_px = 200;
    m.height_px = 160;
    m.f_numbers = {4.0, 16.0};
    m.value.assign(200 * 160, 0.0f);
    m.validity.assign(200 * 160, static_cast<std::uint8_t>(Validity::outside_image));
    std::uint64_t sky = 0;
    for (int y = 0; y < 160; ++y) {
        for (int x = 0; x < 200; ++x) {
            if (test::rho_of_pixel(c, x, y) > 1.0) {
                continue;
            }
            const std::size_t i = static_cast<std::size_t>(y * 200 + x);
            m.validity[i] = 0;
            m.value[i] = 1000.0f;
            ++sky;
        }
    }
    m.value[80 * 200 + 100] = 1e9f;  // the sun, near the centre (vignetting ~1)
    m.validity[80 * 200 + 100] = static_cast<std::uint8_t>(Validity::saturated_all);
    const UtcTime t = UtcTime{} + std::chrono::hours(500000);
    const SkyRadianceSummary s = summarize_for_planning(m, c, t);
    EXPECT_EQ(s.captured_at, t);
    ASSERT_TRUE(s.valid());
    EXPECT_TRUE(s.peak_is_lower_bound);
    EXPECT_NEAR(s.peak_dn_per_exposure / 1e9, 1.0, 1e-3);
    // Low end uses the darker (f/4) vignetting: down to 0.65 at the rim; high end the brighter (~1).
    EXPECT_GT(s.low_dn_per_exposure, 0.6 * 1000.0);
    EXPECT_LT(s.low_dn_per_exposure, 0.75 * 1000.0);
    EXPECT_NEAR(s.high_dn_per_exposure / 1000.0, 1.0, 0.05);
    EXPECT_GT(sky, 10000u);
}

}  // namespace
}  // namespace skyprobe
