// The products of simulated probes against the same products of the simulator's truth of the scene
// (its radiance rendered in the sensor's geometry): illuminance within 1%, the two DNI estimates
// within 2% of each other, the sun's direction within a probe pixel of where the scene put it.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "sim_probe.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/latlong.hpp"

namespace skyprobe {
namespace {

struct Scored {
    SkyProducts probe;
    SkyProducts truth;
};

Scored score(const test::SimProbe& s) {
    const ProbeGeometry probe_geometry = ProbeGeometry::of(s.probe, s.calibration);
    const ProbeGeometry truth_geometry = ProbeGeometry::of(s.truth, s.calibration);
    return {compute_products(s.probe, probe_geometry), compute_products(s.truth, truth_geometry)};
}

void expect_within(const MeasuredValue& probe, const MeasuredValue& truth, double tolerance, const std::string& what) {
    ASSERT_TRUE(probe.value.has_value()) << what << ": " << probe.na_reason;
    ASSERT_TRUE(truth.value.has_value()) << what << ": " << truth.na_reason;
    EXPECT_FALSE(probe.lower_bound) << what;
    EXPECT_NEAR(*probe.value / *truth.value, 1.0, tolerance) << what << ": probe " << *probe.value << " truth " << *truth.value;
}

void expect_illuminance_within_one_percent(const Scored& s) {
    const IlluminanceProducts& p = s.probe.illuminance;
    const IlluminanceProducts& t = s.truth.illuminance;
    expect_within(p.ghi_lx, t.ghi_lx, 0.01, "GHI");
    expect_within(p.dhi_lx, t.dhi_lx, 0.01, "DHI");
    expect_within(p.dni_lx, t.dni_lx, 0.01, "DNI");
    expect_within(p.dni_from_difference_lx, t.dni_from_difference_lx, 0.01, "DNI from (GH - DH)");
    expect_within(p.vertical_lx.N, t.vertical_lx.N, 0.01, "vertical N");
    expect_within(p.vertical_lx.E, t.vertical_lx.E, 0.01, "vertical E");
    expect_within(p.vertical_lx.S, t.vertical_lx.S, 0.01, "vertical S");
    expect_within(p.vertical_lx.W, t.vertical_lx.W, 0.01, "vertical W");
}

test::SimSpec spec_of(WeatherPreset weather) {
    test::SimSpec spec;
    spec.weather = weather;
    return spec;
}

// Where the frozen scene drew the sun.
SkyDirection scene_sun(const test::SimProbe& s, const test::SimSpec& spec) {
    const SunPosition sun = sun_position(s.probe.metadata.site, parse_iso8601(spec.time));
    return {sun.azimuth_deg, sun.apparent_elevation_deg};
}

TEST(IlluminanceAccuracy, ClearSkyAt1200x800IsWithinOnePercentOfTheTruth) {
    // The paper's clear day, the scene whose solar disc spans a few Bayer sites of a 1200x800 frame.
    expect_illuminance_within_one_percent(score(test::shared_probe(spec_of(WeatherPreset::clear))));
}

TEST(IlluminanceAccuracy, APaperProbeAt1024x768KeepsTheSunAndGhiWithinOnePercent) {
    // The disc there spans about two sites: each block's own sites alone put its luminance several
    // percent off.
    test::SimSpec spec = spec_of(WeatherPreset::clear);
    spec.width_px = 1024;
    spec.height_px = 768;
    const Scored s = score(test::shared_probe(spec));
    expect_within(s.probe.sun.illuminance_lx, s.truth.sun.illuminance_lx, 0.01, "sun");
    expect_within(s.probe.illuminance.ghi_lx, s.truth.illuminance.ghi_lx, 0.01, "GHI");
    expect_within(s.probe.illuminance.dni_lx, s.truth.illuminance.dni_lx, 0.01, "DNI");
}

TEST(IlluminanceAccuracy, HazySkyAt1200x800IsWithinOnePercentOfTheTruth) {
    expect_illuminance_within_one_percent(score(test::shared_probe(spec_of(WeatherPreset::hazy))));
}

TEST(IlluminanceAccuracy, OvercastSkyAt1200x800IsWithinOnePercentOfTheTruth) {
    const Scored s = score(test::shared_probe(spec_of(WeatherPreset::overcast)));
    expect_illuminance_within_one_percent(s);
    // No disc: the sun is not visible and its direction is not claimed.
    ASSERT_TRUE(s.probe.sun.visible.value.has_value());
    EXPECT_FALSE(*s.probe.sun.visible.value);
    EXPECT_FALSE(s.probe.sun.azimuth_deg.value.has_value());
    EXPECT_FALSE(s.probe.sun.azimuth_deg.na_reason.empty());
}

TEST(IlluminanceAccuracy, TheTwoDirectNormalEstimatesAgreeWithinTwoPercentOnClearSkies) {
    for (WeatherPreset w : {WeatherPreset::clear, WeatherPreset::hazy}) {
        const SkyProducts p = score(test::shared_probe(spec_of(w))).probe;
        ASSERT_TRUE(p.illuminance.dni_disagreement_fraction.value.has_value()) << to_string(w);
        EXPECT_LT(std::abs(*p.illuminance.dni_disagreement_fraction.value), 0.02) << to_string(w);
        EXPECT_NEAR(*p.illuminance.dni_from_difference_lx.value / *p.illuminance.dni_lx.value, 1.0, 0.02) << to_string(w);
    }
}

TEST(IlluminanceAccuracy, TheSunIsWithinOneProbePixelOfWhereTheSceneDrewItAt1200x800) {
    const test::SimSpec spec = spec_of(WeatherPreset::clear);
    const test::SimProbe& s = test::shared_probe(spec);
    const SkyProducts p = score(s).probe;
    ASSERT_TRUE(p.sun.visible.value.value_or(false));
    ASSERT_TRUE(p.sun.azimuth_deg.value && p.sun.elevation_deg.value);
    const double pixel_deg = 90.0 / s.probe.fisheye.radius_px;
    EXPECT_LT(angular_distance_deg({*p.sun.azimuth_deg.value, *p.sun.elevation_deg.value}, scene_sun(s, spec)), pixel_deg);
    // The light: the disc and its circumsolar cone, most of the clear sun's direct light.
    EXPECT_GT(*p.sun.direct_share.value, 0.8);
    EXPECT_GT(*p.sun.illuminance_lx.value, 0.9 * *p.illuminance.dni_lx.value);
    ASSERT_TRUE(p.sun.ephemeris_offset_deg.value.has_value());
    EXPECT_LT(*p.sun.ephemeris_offset_deg.value, 1.0);  // the probe's ephemeris is at its sun reference time
}

TEST(IlluminanceAccuracy, ASaturatedSunMakesItsFiguresLowerBounds) {
    test::SimProbe s = test::shared_probe(spec_of(WeatherPreset::clear));
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    const SkyProducts before = compute_products(s.probe, g);
    // Mark the sun's pixels as saturated in every frame.
    const auto at = s.calibration.pixel_of_direction({*before.sun.azimuth_deg.value, *before.sun.elevation_deg.value});
    ASSERT_TRUE(at.has_value());
    const int x = static_cast<int>((*at)[0] / 2.0), y = static_cast<int>((*at)[1] / 2.0);
    s.probe.validity[static_cast<std::size_t>(y * s.probe.width_px + x)] = static_cast<std::uint8_t>(Validity::saturated_all);
    const SkyProducts after = compute_products(s.probe, g);
    EXPECT_TRUE(after.illuminance.ghi_lx.lower_bound);
    EXPECT_TRUE(after.illuminance.dni_lx.lower_bound);
    EXPECT_TRUE(after.sun.illuminance_lx.lower_bound);
    // DHI leaves the cone out: a saturated pixel inside it does not bound it.
    EXPECT_FALSE(after.illuminance.dhi_lx.lower_bound);
    EXPECT_FALSE(after.illuminance.vertical_lx.N.lower_bound);  // the sun is in the south
    EXPECT_TRUE(after.illuminance.vertical_lx.S.lower_bound);
}

TEST(IlluminanceAccuracy, TheSunBelowTheHorizonLeavesItsFiguresNotAvailableWithTheReason) {
    test::SimSpec spec;
    spec.time = "2004-02-20T04:00:00Z";  // 20:00 local, after sunset
    const test::SimProbe& s = test::shared_probe(spec);
    const SkyProducts p = compute_products(s.probe, ProbeGeometry::of(s.probe, s.calibration));
    ASSERT_TRUE(p.illuminance.ghi_lx.value.has_value());
    EXPECT_EQ(p.illuminance.dhi_lx, p.illuminance.ghi_lx);
    for (const MeasuredValue* m : {&p.illuminance.dni_lx, &p.illuminance.dni_from_difference_lx, &p.sun.azimuth_deg,
                                   &p.sun.illuminance_lx, &p.sun.direct_share, &p.clouds.fraction}) {
        EXPECT_FALSE(m->value.has_value());
        EXPECT_FALSE(m->na_reason.empty());
    }
    EXPECT_FALSE(p.sun.visible.value.has_value());
    EXPECT_LT(p.sun.ephemeris_elevation_deg, -6.0);
}

TEST(IlluminanceAccuracy, FullSizeClearSkyIsWithinOnePercentAndTheSunWithinFiveHundredthsOfADegree) {
    test::SimSpec spec = spec_of(WeatherPreset::clear);
    spec.width_px = 5616;
    spec.height_px = 3744;
    const test::SimProbe s = test::simulate_probe(spec);
    const Scored scored = score(s);
    expect_illuminance_within_one_percent(scored);
    const SkyProducts& p = scored.probe;
    ASSERT_TRUE(p.sun.azimuth_deg.value && p.sun.elevation_deg.value);
    EXPECT_LT(angular_distance_deg({*p.sun.azimuth_deg.value, *p.sun.elevation_deg.value}, scene_sun(s, spec)), 0.05);
    // Its 2048x1024 lat-long map, the sun moved into the light, keeps its GHI.
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    LatLongOptions o;
    o.sun = SunInMap::remove;
    const LatLongMap map = make_latlong(s.probe, g, o);
    ASSERT_TRUE(map.sun_light.has_value());
    double map_ghi = map.sun_light->illuminance_lx * map.sun_light->direction[1];
    const Rgb& w = s.probe.luminance_weights;
    for (int v = 0; v < map.height_px; ++v) {
        for (int u = 0; u < map.width_px; ++u) {
            const auto d = latlong_pixel_direction(map.width_px, map.height_px, u, v);
            if (d[1] <= 0.0) continue;
            const float* rgb = &map.rgb[3 * (static_cast<std::size_t>(v) * static_cast<std::size_t>(map.width_px) + static_cast<std::size_t>(u))];
            map_ghi += (w[0] * rgb[0] + w[1] * rgb[1] + w[2] * rgb[2]) * d[1] *
                       latlong_pixel_solid_angle_sr(map.width_px, map.height_px, u, v);
        }
    }
    EXPECT_NEAR(map_ghi / *p.illuminance.ghi_lx.value, 1.0, 0.005);
}

}  // namespace
}  // namespace skyprobe
