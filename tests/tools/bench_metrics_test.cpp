// The bench's scoring on hand-made probes whose errors are known exactly.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "skyprobe/bench_metrics.hpp"

namespace skyprobe::bench {
namespace {

Calibration grid(int w, int h, double radius) {
    Calibration c;
    c.id = "bench-test";
    c.width_px = w;
    c.height_px = h;
    c.fisheye = {w / 2.0, h / 2.0, radius, 0.0};
    return c;
}

// A smooth sky, brighter towards the horizon, with a bright sun at `sun`.
std::vector<double> sky(const Calibration& cal, const SkyDirection& sun) {
    std::vector<double> lum(static_cast<std::size_t>(cal.width_px) * cal.height_px, 0.0);
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const auto d = cal.direction_of_pixel(x, y);
            if (!d) continue;
            const double gamma = angular_distance_deg(*d, sun);
            lum[static_cast<std::size_t>(y) * cal.width_px + x] =
                3000.0 + 20.0 * (90.0 - d->elevation_deg) + (gamma < 1.0 ? 1e8 : 0.0);
        }
    }
    return lum;
}

const SkyDirection kSun{135.0, 50.0};

TEST(BenchMetrics, IdenticalProbeScoresZero) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    const auto m = score_luminance(truth, nullptr, truth, cal, kSun);
    EXPECT_EQ(m.sky_rel_rms, 0.0);
    EXPECT_EQ(m.sky_rel_p99, 0.0);
    EXPECT_EQ(m.ghi_err, 0.0);
    ASSERT_TRUE(m.sun_energy_err.has_value());
    EXPECT_EQ(*m.sun_energy_err, 0.0);
    EXPECT_GT(m.scored_pixels, 10000u);
    EXPECT_GT(m.sun_energy_truth_lux, 0.0);
}

TEST(BenchMetrics, UniformScaleErrorIsReportedAndFittedAway) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::vector<double> probe = truth;
    for (auto& v : probe) v *= 1.1;
    const auto m = score_luminance(probe, nullptr, truth, cal, kSun);
    EXPECT_NEAR(m.sky_rel_rms, 0.1, 1e-12);
    EXPECT_NEAR(m.sky_rel_p99, 0.1, 1e-12);
    EXPECT_NEAR(m.ghi_err, 0.1, 1e-12);
    EXPECT_NEAR(*m.sun_energy_err, 0.1, 1e-12);
    ScoreOptions fit;
    fit.fit_global_scale = true;
    const auto f = score_luminance(probe, nullptr, truth, cal, kSun, fit);
    EXPECT_NEAR(f.scale_applied, 1.0 / 1.1, 1e-12);
    EXPECT_LT(f.sky_rel_rms, 1e-12);
}

TEST(BenchMetrics, SunConeIsExcludedFromSkyErrorButCountsInSunEnergy) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::vector<double> probe = truth;
    for (std::size_t i = 0; i < probe.size(); ++i) {
        if (truth[i] > 1e7) probe[i] *= 0.5;  // a clipped sun
    }
    const auto m = score_luminance(probe, nullptr, truth, cal, kSun);
    EXPECT_EQ(m.sky_rel_rms, 0.0);
    ASSERT_TRUE(m.sun_energy_err.has_value());
    EXPECT_GT(*m.sun_energy_err, 0.4);
    EXPECT_GT(m.ghi_err, 0.1);
}

TEST(BenchMetrics, UniformSkyIlluminanceIsPiTimesLuminance) {
    const auto cal = grid(1200, 800, 390.0);
    std::vector<double> lum(static_cast<std::size_t>(cal.width_px) * cal.height_px, 1000.0);
    const auto m = score_luminance(lum, nullptr, lum, cal, SkyDirection{0.0, -30.0});
    EXPECT_NEAR(m.ghi_truth_lux, std::numbers::pi * 1000.0, 0.01 * std::numbers::pi * 1000.0);
    EXPECT_FALSE(m.sun_energy_err.has_value()) << "the sun is below the horizon: no sun energy to compare";
}

TEST(BenchMetrics, NoSampleFractionCountsFlaggedSkyPixels) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::vector<std::uint8_t> validity(truth.size(), static_cast<std::uint8_t>(Validity::outside_image));
    std::size_t sky_pixels = 0, flagged = 0;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            // Well inside the circle (the scoring skips pixels straddling its edge; here those
            // stay marked outside, so both sides count the same pixels).
            if (std::hypot(x + 0.5 - cal.fisheye.center_x_px, y + 0.5 - cal.fisheye.center_y_px) + 1.0 >
                cal.fisheye.radius_px) {
                continue;
            }
            const auto i = static_cast<std::size_t>(y) * cal.width_px + x;
            const bool flag = (sky_pixels++ % 10) == 0;
            flagged += flag;
            validity[i] = static_cast<std::uint8_t>(flag ? Validity::underexposed_all : Validity::valid);
        }
    }
    const auto m = score_luminance(truth, &validity, truth, cal, kSun);
    EXPECT_DOUBLE_EQ(m.no_sample_fraction, static_cast<double>(flagged) / static_cast<double>(sky_pixels));
}

TEST(BenchMetrics, NonFiniteProbeValuesNeverPoisonTheMetrics) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::vector<double> probe = truth;
    probe[static_cast<std::size_t>(80) * 240 + 120] = std::numeric_limits<double>::quiet_NaN();
    probe[static_cast<std::size_t>(81) * 240 + 120] = std::numeric_limits<double>::infinity();
    const auto m = score_luminance(probe, nullptr, truth, cal, kSun);
    EXPECT_TRUE(std::isfinite(m.sky_rel_rms));
    EXPECT_TRUE(std::isfinite(m.ghi_err));
    EXPECT_GT(m.sky_rel_rms, 0.0);
    EXPECT_NEAR(m.sky_rel_p99, 0.0, 1e-12) << "two bad pixels of ~18000 stay out of the 99th percentile";
}

TEST(BenchMetrics, FullSizeImageAveragesOntoAHalfSizeGrid) {
    LinearImage full;
    full.width_px = 8;
    full.height_px = 6;
    full.fisheye = {4.0, 3.0, 3.0, 0.0};
    full.rgb.resize(8 * 6 * 3);
    for (int y = 0; y < 6; ++y) {
        for (int x = 0; x < 8; ++x) {
            for (int c = 0; c < 3; ++c) full.rgb[3 * (y * 8 + x) + c] = static_cast<float>(y * 8 + x);
        }
    }
    const FisheyeGeometry half{2.0, 1.5, 1.5, 0.0};
    const auto lum = luminance_on_grid(full, {0.2126, 0.7152, 0.0722}, half, 4, 3);
    ASSERT_EQ(lum.size(), 12u);
    // Probe pixel (1, 1) covers full pixels (2..3, 2..3): values 18, 19, 26, 27.
    EXPECT_NEAR(lum[1 * 4 + 1], (18 + 19 + 26 + 27) / 4.0, 1e-5);
    EXPECT_NEAR(lum[0], (0 + 1 + 8 + 9) / 4.0, 1e-5);
    FisheyeGeometry rotated = half;
    rotated.north_azimuth_deg = 10.0;
    EXPECT_THROW(luminance_on_grid(full, {0.2126, 0.7152, 0.0722}, rotated, 4, 3), std::invalid_argument);
}

TEST(BenchMetrics, MismatchedSizesAreRejected) {
    const auto cal = grid(240, 160, 76.0);
    const std::vector<double> a(100, 1.0), b(240 * 160, 1.0);
    EXPECT_THROW(score_luminance(a, nullptr, b, cal, kSun), std::invalid_argument);
}

}  // namespace
}  // namespace skyprobe::bench
