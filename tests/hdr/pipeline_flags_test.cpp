// The probe's sun_moment_mixed flag, end to end on the simulator: capture_probe carries the merge's
// moment disagreement in the sun's region (MergedMosaic::sun_region_moment_disagreement) into the
// probe's flags.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe {
namespace {

struct SceneSpec {
    WeatherPreset weather = WeatherPreset::clear;
    std::uint64_t seed = 7;
    Site site{34.02, -118.29, 100.0};           // Los Angeles, the paper's roof
    const char* time = "2026-06-21T19:50:00Z";  // the sun ~79 degrees up
    bool frozen = false;
};

std::vector<std::string> probe_flags(const SceneSpec& spec, const std::string& strategy) {
    SceneConfig scene;
    scene.site = spec.site;
    scene.weather = spec.weather;
    scene.seed = spec.seed;
    const UtcTime start = parse_iso8601(spec.time);
    if (spec.frozen) scene.frozen_at = start;
    SimRigConfig rig = SimRigConfig::with_size(600, 400);
    rig.sensor.noise = false;
    ManualClock clock(start);
    SimulatedCamera camera(scene, rig, clock);
    PipelineOptions options;
    options.strategy = strategy;
    options.site = scene.site;
    options.limits.thresholds.tolerance_pixels = 0;  // the disc is about one pixel of this frame
    return capture_probe(camera, camera.true_calibration(), options, clock).probe.metadata.flags;
}

bool has(const std::vector<std::string>& flags, const std::string& flag) {
    return std::find(flags.begin(), flags.end(), flag) != flags.end();
}

// Clear sky: the disc, valid only in the shortest frame, is most of the region's value.
TEST(PipelineFlags, ClearHighSunRestsOnTheShortestFrame) {
    const auto flags = probe_flags({WeatherPreset::clear}, "paper");
    EXPECT_FALSE(has(flags, "sun_moment_mixed"));
    EXPECT_FALSE(has(flags, "sun_clipped"));
}

// Overcast through the fixed seven frames: the hidden sun's region is valid in the longer frames and
// mostly rests on them (its shortest-frame share is below one half, which the flag's former
// criterion took for mixed moments), but the slow overcast barely changes during the bracket (the
// bench at 1200x800: sun energy within 0.40%), so nothing says the moments differ.
TEST(PipelineFlags, OvercastOnTheFixedBracketIsOneMoment) {
    EXPECT_FALSE(has(probe_flags({WeatherPreset::overcast}, "fixed"), "sun_moment_mixed"));
}

// A sky standing still (frozen scene) is one moment, however little of the region the shortest
// frame holds.
TEST(PipelineFlags, AStillBrokenSkyIsOneMoment) {
    const SceneSpec still{WeatherPreset::broken, 2, {33.98, -118.44, 10.0}, "2026-06-21T16:33:58Z", true};
    EXPECT_FALSE(has(probe_flags(still, "fixed"), "sun_moment_mixed"));
}

// The bench's sun_behind_cloud: broken clouds cross the sun during the bracket (the disc's
// brightness swings ~10x between frames) and the shortest frame reads the dimmed region below its
// floor, so which moment the region shows cannot be measured.
TEST(PipelineFlags, CloudsCrossingTheSunMixMoments) {
    const SceneSpec moving{WeatherPreset::broken, 2, {33.98, -118.44, 10.0}, "2026-06-21T16:33:58Z", false};
    EXPECT_TRUE(has(probe_flags(moving, "paper"), "sun_moment_mixed"));
}

}  // namespace
}  // namespace skyprobe
