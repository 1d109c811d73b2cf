// The bench's scoring on hand-made probes whose errors are known exactly.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "skyprobe/bench/metrics.hpp"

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
    // The integrals run on a float probe grid (hdr/integrals.hpp), so they agree to float precision.
    EXPECT_NEAR(m.ghi_err, 0.1, 1e-6);
    EXPECT_NEAR(*m.sun_energy_err, 0.1, 1e-6);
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

TEST(BenchMetrics, IntegralsAreScoredAgainstTheScenesTruthWithTheSamplingApart) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    // A sampled truth 5% below the scene's, and a probe that is a perfect merge of it.
    std::vector<double> sampled = truth;
    for (auto& v : sampled) v *= 0.95;
    const auto m = score_luminance(sampled, nullptr, truth, sampled, cal, kSun);
    ASSERT_TRUE(m.sun_energy_err.has_value());
    ASSERT_TRUE(m.sun_sampling_err.has_value());
    ASSERT_TRUE(m.sun_merge_err.has_value());
    EXPECT_NEAR(*m.sun_energy_err, 0.05, 1e-6) << "against the scene: the sampling's deficit is the error";
    EXPECT_NEAR(*m.sun_sampling_err, -0.05, 1e-6) << "signed: the sampled sun holds less";
    EXPECT_NEAR(*m.sun_merge_err, 0.0, 1e-6) << "the merge costs nothing";
    EXPECT_NEAR(m.sun_energy_sampled_lux, 0.95 * m.sun_energy_truth_lux, 1e-6 * m.sun_energy_truth_lux);
    EXPECT_NEAR(m.ghi_sampled_lux, 0.95 * m.ghi_truth_lux, 1e-6 * m.ghi_truth_lux);
    // GHI is scored the same way, and so is the per-pixel sky error.
    EXPECT_NEAR(m.ghi_err, 0.05, 1e-6);
    ASSERT_TRUE(m.ghi_merge_err.has_value());
    EXPECT_NEAR(*m.ghi_merge_err, 0.0, 1e-6);
    ASSERT_TRUE(m.ghi_sampling_err.has_value());
    EXPECT_NEAR(*m.ghi_sampling_err, -0.05, 1e-6);
    EXPECT_NEAR(m.sky_rel_rms, 0.05, 1e-12);
    ASSERT_TRUE(m.sky_sampling_rel_rms.has_value()) << "the floor a perfect merge reaches";
    EXPECT_NEAR(*m.sky_sampling_rel_rms, 0.05, 1e-12);
    // The scene's truth itself, scored as a probe: no error, and the merge figure is the sampling's.
    const auto t = score_luminance(truth, nullptr, truth, sampled, cal, kSun);
    EXPECT_NEAR(*t.sun_energy_err, 0.0, 1e-6);
    EXPECT_NEAR(*t.sun_merge_err, 1.0 / 0.95 - 1.0, 1e-6);
    // Without a sampled truth the sun is scored against the scene's, and there is no sampling column.
    const auto plain = score_luminance(sampled, nullptr, truth, cal, kSun);
    EXPECT_NEAR(*plain.sun_energy_err, 0.05, 1e-6);
    EXPECT_FALSE(plain.sun_sampling_err.has_value());
    EXPECT_NEAR(plain.ghi_err, 0.05, 1e-6);
    EXPECT_FALSE(plain.ghi_sampling_err.has_value());
    EXPECT_FALSE(plain.sun_merge_err.has_value());
    EXPECT_FALSE(plain.ghi_merge_err.has_value());
    EXPECT_FALSE(plain.sky_sampling_rel_rms.has_value());
    EXPECT_EQ(plain.sun_energy_sampled_lux, 0.0);
}

TEST(BenchMetrics, NoSunNoSamplingError) {
    const auto cal = grid(240, 160, 76.0);
    std::vector<double> lum(static_cast<std::size_t>(cal.width_px) * cal.height_px, 1000.0);
    const auto m = score_luminance(lum, nullptr, lum, lum, cal, SkyDirection{0.0, -30.0});
    EXPECT_FALSE(m.sun_energy_err.has_value());
    EXPECT_FALSE(m.sun_sampling_err.has_value());
    ASSERT_TRUE(m.ghi_sampling_err.has_value()) << "the sky still lights the ground";
    EXPECT_NEAR(*m.ghi_sampling_err, 0.0, 1e-9);
}

// Sensor-size calibration with identity colour matrices: camera RGB is Rec.709 RGB, so what the CFA
// sampling does to a feature can be written down.
Calibration sensor(int w, int h, double radius) {
    Calibration c = grid(w, h, radius);
    c.luminance_weights = {0.2126, 0.7152, 0.0722};
    return c;
}

double block_luminance(const Probe& p, int i, int j) {
    const std::size_t o =
        3 * (static_cast<std::size_t>(j) * static_cast<std::size_t>(p.width_px) + static_cast<std::size_t>(i));
    return p.luminance_weights[0] * p.rgb_cd_m2[o] + p.luminance_weights[1] * p.rgb_cd_m2[o + 1] +
           p.luminance_weights[2] * p.rgb_cd_m2[o + 2];
}

TEST(DevelopedTruth, AGreySkyIsKeptAndAOnePixelDiscIsWhatItsCfaSiteSees) {
    const auto cal = sensor(64, 48, 30.0);
    std::vector<float> rgb(3 * 64 * 48, 1000.0f);
    auto set_white = [&](int x, int y, float v) {
        for (int c = 0; c < 3; ++c) rgb[3 * (static_cast<std::size_t>(y) * 64 + x) + c] = v;
    };
    constexpr float kDisc = 1.0e6f;
    set_white(33, 25, kDisc);  // RGGB: a blue site (odd column, odd row), in block (16, 12)
    set_white(34, 25, kDisc);  // a green site, in block (17, 12)
    const Probe p = developed_truth(rgb, cal, CfaPattern::rggb(), DemosaicMode::half_size);
    ASSERT_EQ(p.width_px, 32);
    ASSERT_EQ(p.height_px, 24);
    // A uniform grey is sampled exactly (every colour sees the same value).
    EXPECT_NEAR(block_luminance(p, 10, 10), 1000.0, 1e-3);
    EXPECT_EQ(p.validity[10 * 32 + 10], static_cast<std::uint8_t>(Validity::valid));
    // The truth's block holds a quarter of the disc's excess over the sky; the probe's block sees it
    // only in its site's colour: blue keeps 0.0722 of the white's luminance, one of two greens 0.7152 / 2.
    const double truth_excess = (kDisc - 1000.0) / 4.0;
    EXPECT_NEAR((block_luminance(p, 16, 12) - 1000.0) / truth_excess, 0.0722 / 0.25, 1e-6);
    EXPECT_NEAR((block_luminance(p, 17, 12) - 1000.0) / truth_excess, 0.7152 / 2.0 / 0.25, 1e-6);
    // Outside the image circle: no sample.
    EXPECT_EQ(p.validity[0], static_cast<std::uint8_t>(Validity::outside_image));
    // Full size keeps the grid of the sensor.
    const Probe full = developed_truth(rgb, cal, CfaPattern::rggb(), DemosaicMode::full_size);
    EXPECT_EQ(full.width_px, 64);
    EXPECT_NEAR(block_luminance(full, 20, 20), 1000.0, 1e-3);
}

TEST(DevelopedTruth, ATruthOfTheWrongSizeIsRejected) {
    const auto cal = sensor(64, 48, 30.0);
    const std::vector<float> rgb(3 * 64 * 47, 1.0f);
    EXPECT_THROW(developed_truth(rgb, cal, CfaPattern::rggb(), DemosaicMode::half_size), std::invalid_argument);
}

TEST(BenchMetrics, UniformSkyIlluminanceIsPiTimesLuminance) {
    const auto cal = grid(1200, 800, 390.0);
    std::vector<double> lum(static_cast<std::size_t>(cal.width_px) * cal.height_px, 1000.0);
    const auto m = score_luminance(lum, nullptr, lum, cal, SkyDirection{0.0, -30.0});
    EXPECT_NEAR(m.ghi_truth_lux, std::numbers::pi * 1000.0, 0.01 * std::numbers::pi * 1000.0);
    EXPECT_FALSE(m.sun_energy_err.has_value()) << "the sun is below the horizon: no sun energy to compare";
}

// Validity codes for the grid: pixels well inside the circle get codes from `flag_of(k)` (k counts
// them), the rest stay outside_image (the scoring skips pixels straddling the edge; marking them
// outside keeps both sides of each count on the same pixels).
template <class Fn>
std::vector<std::uint8_t> validity_inside(const Calibration& cal, Fn&& flag_of, std::size_t& inside) {
    std::vector<std::uint8_t> validity(static_cast<std::size_t>(cal.width_px) * cal.height_px,
                                       static_cast<std::uint8_t>(Validity::outside_image));
    inside = 0;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            if (std::hypot(x + 0.5 - cal.fisheye.center_x_px, y + 0.5 - cal.fisheye.center_y_px) + 1.0 >
                cal.fisheye.radius_px) {
                continue;
            }
            validity[static_cast<std::size_t>(y) * cal.width_px + x] = static_cast<std::uint8_t>(flag_of(inside++));
        }
    }
    return validity;
}

TEST(BenchMetrics, NoSampleFractionCountsFlaggedSkyPixels) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::size_t sky_pixels = 0;
    const auto validity = validity_inside(
        cal,
        [](std::size_t k) {
            return k % 10 == 0 ? Validity::underexposed_all : k % 10 == 1 ? Validity::saturated_all : Validity::valid;
        },
        sky_pixels);
    std::size_t underexposed = 0, saturated = 0;
    for (const auto v : validity) {
        underexposed += v == static_cast<std::uint8_t>(Validity::underexposed_all);
        saturated += v == static_cast<std::uint8_t>(Validity::saturated_all);
    }
    const auto m = score_luminance(truth, &validity, truth, cal, kSun);
    EXPECT_EQ(m.sky_pixels, sky_pixels);
    EXPECT_EQ(m.underexposed_pixels, underexposed);
    EXPECT_EQ(m.saturated_pixels, saturated);
    EXPECT_EQ(m.non_finite_pixels, 0u);
    EXPECT_DOUBLE_EQ(m.no_sample_fraction,
                     static_cast<double>(underexposed + saturated) / static_cast<double>(sky_pixels));
    EXPECT_TRUE(m.ghi_lower_bound) << "saturated pixels are in the GHI integral, which is then a lower bound";
    EXPECT_TRUE(m.sky_error_defined());
}

TEST(BenchMetrics, ASkyWithoutAnyValidSampleHasNoSkyError) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::size_t sky_pixels = 0;
    const auto validity = validity_inside(cal, [](std::size_t) { return Validity::underexposed_all; }, sky_pixels);
    std::vector<double> probe = truth;
    for (auto& v : probe) v *= 1.2;
    const auto m = score_luminance(probe, &validity, truth, cal, kSun);
    EXPECT_FALSE(m.sky_error_defined());
    EXPECT_EQ(m.scored_pixels, 0u);
    EXPECT_EQ(m.no_sample_fraction, 1.0);
    EXPECT_NEAR(m.no_sample_rel_rms, 0.2, 1e-9) << "the estimate's error is still measured, apart";
    EXPECT_NEAR(m.ghi_err, 0.2, 1e-6);
}

TEST(BenchMetrics, SkyErrorIsOnlyOverPixelsWithAValidSample) {
    const auto cal = grid(240, 160, 76.0);
    const auto truth = sky(cal, kSun);
    std::size_t sky_pixels = 0;
    const auto validity = validity_inside(
        cal, [](std::size_t k) { return k % 4 == 0 ? Validity::underexposed_all : Validity::valid; }, sky_pixels);
    // The flagged pixels carry the longest frame's noisy estimate (here: 3x truth); the valid ones
    // are 1% high. Mixed in, the flagged quarter would dominate the RMS.
    std::vector<double> probe = truth;
    for (std::size_t i = 0; i < probe.size(); ++i) {
        probe[i] *= validity[i] == static_cast<std::uint8_t>(Validity::underexposed_all) ? 3.0 : 1.01;
    }
    const auto m = score_luminance(probe, &validity, truth, cal, kSun);
    EXPECT_NEAR(m.sky_rel_rms, 0.01, 1e-9);
    EXPECT_NEAR(m.sky_rel_p99, 0.01, 1e-9);
    EXPECT_NEAR(m.no_sample_fraction, 0.25, 0.01);
    EXPECT_FALSE(m.ghi_lower_bound) << "no saturated pixel";
    // The flagged pixels' own error is reported apart.
    EXPECT_NEAR(m.no_sample_rel_rms, 2.0, 1e-9);
    EXPECT_GT(m.no_sample_scored_pixels, m.scored_pixels / 4);
    // Without the validity channel the same values are all "sampled" and the error is far larger.
    const auto blind = score_luminance(probe, nullptr, truth, cal, kSun);
    EXPECT_GT(blind.sky_rel_rms, 0.5);
    EXPECT_EQ(blind.no_sample_fraction, 0.0);
    EXPECT_EQ(blind.no_sample_scored_pixels, 0u);
    EXPECT_GT(blind.scored_pixels, m.scored_pixels);
    // The integrals keep every sky pixel, flagged ones included: the same GHI either way (up to the
    // ring at the circle's edge that only the blind score includes), and more wrong than the valid
    // pixels' 1%.
    EXPECT_NEAR(m.ghi_err, blind.ghi_err, 1e-5);
    EXPECT_GT(m.ghi_err, 0.02);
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
    EXPECT_GT(m.ghi_err, 0.0) << "the two pixels integrate as zero";
    EXPECT_EQ(m.non_finite_pixels, 2u);
    EXPECT_EQ(m.sky_rel_rms, 0.0) << "non-finite pixels have no sample: counted, not scored";
    EXPECT_EQ(m.no_sample_scored_pixels, 0u) << "a non-finite value has no error to measure";
    EXPECT_DOUBLE_EQ(m.no_sample_fraction, 2.0 / static_cast<double>(m.sky_pixels));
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
