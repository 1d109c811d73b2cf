// Cloud fraction and mask of simulated probes against the simulator's cloud mask (cloud where the line
// of sight's optical depth reaches kTruthCloudMinOpticalDepth), on the probe's half-size grid.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "sim_probe.hpp"
#include "skyprobe/products/clouds.hpp"
#include "skyprobe/products/compute.hpp"

namespace skyprobe {
namespace {

struct CloudScore {
    double fraction = 0.0;        // the probe's
    double truth_fraction = 0.0;  // the truth mask's, solid-angle weighted over the same classified pixels
    double agreement = 0.0;       // share of classified sky pixels where the two agree
};

// A probe pixel is cloud in the truth when most of the sensor pixels it covers are.
CloudScore score(const test::SimProbe& s) {
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    const CloudDetection d = detect_clouds(s.probe, g, s.probe.metadata.sun);
    EXPECT_TRUE(d.fraction.value.has_value()) << d.fraction.na_reason;
    const int scale = s.cloud_mask.width_px / s.probe.width_px;
    double agree = 0.0, pixels = 0.0, cloud_sr = 0.0, sky_sr = 0.0;
    for (std::size_t k = 0; k < g.size(); ++k) {
        const std::size_t o = g.pixel_index(k);
        const auto c = static_cast<CloudClass>(d.mask.classes[o]);
        if (c != CloudClass::cloud && c != CloudClass::clear) continue;
        const int x = static_cast<int>(o % static_cast<std::size_t>(s.probe.width_px));
        const int y = static_cast<int>(o / static_cast<std::size_t>(s.probe.width_px));
        int cloudy = 0, counted = 0;
        for (int b = 0; b < scale; ++b) {
            for (int a = 0; a < scale; ++a) {
                const std::uint8_t t = s.cloud_mask.cloud[static_cast<std::size_t>(y * scale + b) * static_cast<std::size_t>(s.cloud_mask.width_px) +
                                                         static_cast<std::size_t>(x * scale + a)];
                if (t == kTruthCloudNotSky) continue;
                ++counted;
                cloudy += t;
            }
        }
        if (counted == 0) continue;
        const bool truth_cloud = 2 * cloudy >= counted;
        pixels += 1.0;
        agree += (truth_cloud == (c == CloudClass::cloud)) ? 1.0 : 0.0;
        sky_sr += g.solid_angle_sr(k);
        if (truth_cloud) cloud_sr += g.solid_angle_sr(k);
    }
    return {d.fraction.value.value_or(-1.0), cloud_sr / sky_sr, agree / pixels};
}

test::SimSpec spec_of(WeatherPreset weather, std::uint64_t seed) {
    test::SimSpec spec;
    spec.weather = weather;
    spec.seed = seed;
    return spec;
}

TEST(Clouds, ScatteredAndBrokenSkiesMatchTheSimulatorsMask) {
    for (WeatherPreset w : {WeatherPreset::scattered, WeatherPreset::broken}) {
        for (std::uint64_t seed : {3u, 11u}) {
            const CloudScore s = score(test::shared_probe(spec_of(w, seed)));
            EXPECT_NEAR(s.fraction, s.truth_fraction, 0.05) << to_string(w) << " seed " << seed;
            EXPECT_GE(s.agreement, 0.90) << to_string(w) << " seed " << seed;
        }
    }
}

TEST(Clouds, AHazySkyIsClearBecauseTheTurbidityIsFittedToIt) {
    for (std::uint64_t seed : {3u, 11u}) {
        const CloudScore hazy = score(test::shared_probe(spec_of(WeatherPreset::hazy, seed)));
        EXPECT_EQ(hazy.truth_fraction, 0.0);
        EXPECT_LT(hazy.fraction, 0.02) << "seed " << seed;  // haze whitens the horizon: it is not cloud
    }
}

TEST(Clouds, AClearSkyIsClearAndAnOvercastCloudedEvenAroundTheSun) {
    const CloudScore clear = score(test::shared_probe(spec_of(WeatherPreset::clear, 3)));
    EXPECT_EQ(clear.truth_fraction, 0.0);
    EXPECT_LT(clear.fraction, 0.02);  // the glare around the sun is not cloud
    const CloudScore overcast = score(test::shared_probe(spec_of(WeatherPreset::overcast, 3)));
    EXPECT_GT(overcast.fraction, 0.98);
    EXPECT_GE(overcast.agreement, 0.98);
}

TEST(Clouds, TheMaskMarksTheSunsConeAndPixelsWithoutASampleUnknown) {
    test::SimProbe s = test::shared_probe(spec_of(WeatherPreset::scattered, 3));
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    const std::size_t o = g.pixel_index(g.size() / 2);
    s.probe.validity[o] = static_cast<std::uint8_t>(Validity::underexposed_all);
    const CloudDetection d = detect_clouds(s.probe, g, s.probe.metadata.sun);
    EXPECT_EQ(static_cast<CloudClass>(d.mask.classes[o]), CloudClass::unknown);
    const auto at = s.calibration.pixel_of_direction(s.probe.metadata.sun.direction());
    ASSERT_TRUE(at.has_value());
    const std::size_t sun = static_cast<std::size_t>((*at)[1] / 2) * static_cast<std::size_t>(s.probe.width_px) +
                            static_cast<std::size_t>((*at)[0] / 2);
    EXPECT_EQ(static_cast<CloudClass>(d.mask.classes[sun]), CloudClass::unknown);
    EXPECT_EQ(static_cast<CloudClass>(d.mask.classes[0]), CloudClass::not_sky);  // a corner, outside the circle
}

TEST(Clouds, AfterDuskThereIsNoFraction) {
    const test::SimProbe& s = test::shared_probe({.time = "2004-02-20T04:00:00Z"});
    const CloudDetection d = detect_clouds(s.probe, ProbeGeometry::of(s.probe, s.calibration), s.probe.metadata.sun);
    EXPECT_FALSE(d.fraction.value.has_value());
    EXPECT_NE(d.fraction.na_reason.find("below the horizon"), std::string::npos);
}

}  // namespace
}  // namespace skyprobe
