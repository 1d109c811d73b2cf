// The coverage bound: interval stabbing on scenes whose answer is known, a brute-force check on a
// tiny scene, and the simulator's raw truth against the frames it renders.
#include "skyprobe/bench/coverage.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

#include "skyprobe/base/clock.hpp"

namespace skyprobe::bench {
namespace {

const Site kLosAngeles{33.98, -118.44, 30.0};
UtcTime high_sun_time() { return parse_iso8601("2026-04-15T19:55:00Z"); }

SimulatedCamera small_camera(Clock& clock, WeatherPreset weather, int w = 60, int h = 40) {
    SceneConfig s;
    s.site = kLosAngeles;
    s.weather = weather;
    s.seed = 7;
    return SimulatedCamera(s, SimRigConfig::with_size(w, h), clock);
}

// A calibration without vignetting, so a pixel's DN is radiance x exposure factor exactly.
Calibration flat(Calibration c) {
    c.vignetting = {{4.0, {1.0}}, {16.0, {1.0}}};
    return c;
}

TEST(CoverageBound, StabbingPicksRightEndsAndIsMinimal) {
    EXPECT_TRUE(fewest_stabbing_points({}).empty());
    EXPECT_EQ(fewest_stabbing_points({{3, 3}}), std::vector<int>{3});
    // [0,2] and [1,3] share 2; [4,5] needs its own.
    EXPECT_EQ(fewest_stabbing_points({{4, 5}, {0, 2}, {1, 3}}), (std::vector<int>{2, 5}));
    // Nested intervals: one point in the innermost.
    EXPECT_EQ(fewest_stabbing_points({{0, 9}, {2, 7}, {4, 5}}), std::vector<int>{5});
    // Disjoint unit intervals: one each.
    EXPECT_EQ(fewest_stabbing_points({{0, 0}, {2, 2}, {4, 4}}), (std::vector<int>{0, 2, 4}));
    EXPECT_THROW(fewest_stabbing_points({{3, 2}}), std::invalid_argument);
}

TEST(CoverageBound, StabbingMatchesBruteForceOnRandomIntervals) {
    std::mt19937 rng(11);
    for (int trial = 0; trial < 200; ++trial) {
        const int n = 8;
        std::vector<std::pair<int, int>> intervals;
        const int count = 1 + static_cast<int>(rng() % 6);
        for (int i = 0; i < count; ++i) {
            const int a = static_cast<int>(rng() % n);
            const int b = a + static_cast<int>(rng() % static_cast<unsigned>(n - a));
            intervals.emplace_back(a, b);
        }
        int best = n + 1;
        for (unsigned subset = 0; subset < (1u << n); ++subset) {
            bool all = true;
            for (const auto& [a, b] : intervals) {
                bool hit = false;
                for (int k = a; k <= b; ++k) hit = hit || ((subset >> k) & 1u);
                all = all && hit;
            }
            if (all) best = std::min(best, __builtin_popcount(subset));
        }
        EXPECT_EQ(static_cast<int>(fewest_stabbing_points(intervals).size()), best) << "trial " << trial;
    }
}

TEST(CoverageBound, KnownTwoLevelSkyNeedsTwoFrames) {
    ManualClock clock(high_sun_time());
    const SimulatedCamera camera = small_camera(clock, WeatherPreset::clear);
    const Calibration cal = flat(camera.true_calibration());
    // Ladder 1, 8, 64 (exposure factors at f/1-equivalent: t/N² with N = 4).
    const std::vector<ExposureSettings> ladder{{4.0, 16.0, 100}, {4.0, 128.0, 100}, {4.0, 1024.0, 100}};
    ExposureThresholds th;  // [500, 9000) DN at the reference white level
    std::vector<float> radiance(static_cast<std::size_t>(cal.width_px * cal.height_px), 0.0f);
    // Every sky pixel at 1000 DN per unit factor: valid at factor 1 only (8000 at 8 is valid too,
    // 64000 at 64 is not): one frame.
    std::fill(radiance.begin(), radiance.end(), 1000.0f);
    CoverageBound b = coverage_bound(radiance, cal, ladder, th, th.reference_white_level_dn);
    EXPECT_EQ(b.frames, 1);
    EXPECT_EQ(b.uncoverable_pixels, 0u);
    EXPECT_GT(b.sky_pixels, 1000u);
    // The left half at 1000 (factors 1 and 8), the right at 10 (factor 64 only: 640 DN): two frames,
    // the 8 and the 64 (greedy takes right ends).
    for (int y = 0; y < cal.height_px; ++y)
        for (int x = cal.width_px / 2; x < cal.width_px; ++x)
            radiance[static_cast<std::size_t>(y * cal.width_px + x)] = 10.0f;
    b = coverage_bound(radiance, cal, ladder, th, th.reference_white_level_dn);
    ASSERT_EQ(b.frames, 2);
    EXPECT_DOUBLE_EQ(b.chosen[0].shutter_s, 128.0);
    EXPECT_DOUBLE_EQ(b.chosen[1].shutter_s, 1024.0);
    // A sky too dark for every frame: nothing to cover, every pixel uncoverable.
    std::fill(radiance.begin(), radiance.end(), 1.0f);
    b = coverage_bound(radiance, cal, ladder, th, th.reference_white_level_dn);
    EXPECT_EQ(b.frames, 0);
    EXPECT_EQ(b.uncoverable_pixels, b.sky_pixels);
    EXPECT_THROW(coverage_bound(std::vector<float>(3), cal, ladder, th, 16380), std::invalid_argument);
}

TEST(CoverageBound, MatchesBruteForceOnATinySimulatedScene) {
    ManualClock clock(high_sun_time());
    const SimulatedCamera camera = small_camera(clock, WeatherPreset::scattered, 120, 80);
    const Calibration cal = camera.true_calibration();
    const std::vector<float> radiance = camera.render_raw_radiance(high_sun_time());
    // Ten rungs two stops apart from f/16 1/8000 s up, one aperture so every pixel's valid rungs are
    // an interval.
    std::vector<ExposureSettings> ladder;
    for (int k = 0; k < 10; ++k) ladder.push_back({16.0, std::exp2(2.0 * k) / 8000.0, 100});
    const ExposureThresholds th;
    const CoverageBound b = coverage_bound(radiance, cal, ladder, th, camera.rig().sensor.white_level_dn);
    const SkyMask mask(cal, cal.width_px, cal.height_px);
    auto valid = [&](int x, int y, const ExposureSettings& s) {
        const double rho =
            std::min(1.0, std::hypot(x + 0.5 - cal.fisheye.center_x_px, y + 0.5 - cal.fisheye.center_y_px) /
                              cal.fisheye.radius_px);
        const double dn = radiance[static_cast<std::size_t>(y * cal.width_px + x)] * exposure_factor(s) *
                          cal.vignetting_at(s.f_number, rho);
        return dn >= th.underexposed_dn && dn < th.saturated_dn;
    };
    int best = 100;
    for (unsigned subset = 0; subset < (1u << ladder.size()); ++subset) {
        bool all = true;
        for (const auto& span : mask.spans()) {
            for (int x = span.x_begin; x < span.x_end && all; ++x) {
                bool coverable = false, hit = false;
                for (std::size_t k = 0; k < ladder.size(); ++k) {
                    const bool v = valid(x, span.y, ladder[k]);
                    coverable = coverable || v;
                    hit = hit || (v && ((subset >> k) & 1u));
                }
                all = all && (hit || !coverable);
            }
        }
        if (all) best = std::min(best, __builtin_popcount(subset));
    }
    EXPECT_EQ(b.frames, best);
    EXPECT_GE(b.frames, 2) << "a scattered sky with the sun spans more than one frame";
}

TEST(CoverageBound, RawTruthIsWhatTheNoiseFreeCameraRecords) {
    ManualClock clock(high_sun_time());
    SceneConfig s;
    s.site = kLosAngeles;
    s.weather = WeatherPreset::clear;
    s.frozen_at = high_sun_time();
    SimRigConfig rig = SimRigConfig::with_size(60, 40);
    rig.sensor.noise = false;
    const SimulatedCamera camera(s, rig, clock);
    const Calibration cal = camera.true_calibration();
    const std::vector<float> radiance = camera.render_raw_radiance(high_sun_time());
    const ExposureSettings settings{4.0, 1.0, 100};
    const RawFrame frame = camera.render_frame(settings, high_sun_time(), high_sun_time());
    int compared = 0;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const double rho = std::hypot(x + 0.5 - cal.fisheye.center_x_px, y + 0.5 - cal.fisheye.center_y_px) /
                               cal.fisheye.radius_px;
            if (rho > 1.0) continue;
            const double expected = radiance[static_cast<std::size_t>(y * cal.width_px + x)] *
                                    exposure_factor(settings) * cal.vignetting_at(4.0, rho);
            if (expected < 100.0 || expected > 9000.0) continue;  // inside the linear range, above quantisation
            EXPECT_NEAR(frame.at(x, y) - frame.black_level_dn, expected, 2.5) << x << "," << y;
            ++compared;
        }
    }
    EXPECT_GT(compared, 500);
}

TEST(CoverageBound, LadderFollowsTheStrategiesApertureSplitAndLimits) {
    ManualClock clock(high_sun_time());
    const SimulatedCamera camera = small_camera(clock, WeatherPreset::clear);
    StrategyLimits limits;
    const auto ladder = coverage_ladder(camera.capabilities(), limits);
    ASSERT_FALSE(ladder.empty());
    for (std::size_t k = 1; k < ladder.size(); ++k) {
        EXPECT_LE(exposure_factor(ladder[k - 1]), exposure_factor(ladder[k]));
    }
    for (const auto& s : ladder) {
        EXPECT_EQ(s.iso, 100);
        EXPECT_LE(s.shutter_s, limits.max_exposure_s * (1.0 + 1e-6));
        EXPECT_EQ(s.f_number, s.shutter_s < limits.shortest_wide_shutter_s * (1.0 - 1e-6) ? 16.0 : 4.0);
    }
    // With ISO and long exposures allowed the ladder reaches further, at the top ISO beyond 2 s.
    limits.max_iso = 3200;
    limits.long_exposure_cap_s = 8.0;
    const auto gained = coverage_ladder(camera.capabilities(), limits);
    EXPECT_GT(exposure_factor(gained.back()), exposure_factor(ladder.back()) * 16.0);
    EXPECT_EQ(gained.back().iso, 3200);
    EXPECT_GT(gained.back().shutter_s, limits.max_exposure_s);
}

}  // namespace
}  // namespace skyprobe::bench
