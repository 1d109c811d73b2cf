// The probe's sun_moment_mixed flag, end to end on the simulator: capture_probe carries the merge's
// share of the sun region resting on the shortest frame's valid samples into the probe's flags.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "skyprobe/capture/clock.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe {
namespace {

std::vector<std::string> probe_flags(WeatherPreset weather, const std::string& strategy) {
    SceneConfig scene;
    scene.site = {34.02, -118.29, 100.0};  // Los Angeles, the paper's roof
    scene.weather = weather;
    scene.seed = 7;
    const UtcTime noon = parse_iso8601("2026-06-21T19:50:00Z");  // the sun ~79 degrees up
    SimRigConfig rig = SimRigConfig::with_size(600, 400);
    rig.sensor.noise = false;
    ManualClock clock(noon);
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
    const auto flags = probe_flags(WeatherPreset::clear, "paper");
    EXPECT_FALSE(has(flags, "sun_moment_mixed"));
    EXPECT_FALSE(has(flags, "sun_clipped"));
}

// Overcast through the fixed seven frames: the hidden sun's region is valid in longer frames too,
// and their (inverse-variance heavier) samples from other moments carry most of it.
TEST(PipelineFlags, OvercastOnTheFixedBracketMixesMoments) {
    EXPECT_TRUE(has(probe_flags(WeatherPreset::overcast, "fixed"), "sun_moment_mixed"));
}

}  // namespace
}  // namespace skyprobe
