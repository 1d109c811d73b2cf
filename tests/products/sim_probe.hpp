// A probe of a simulated sky, noise-free and with the scene frozen at the capture's time, beside the
// simulator's truth of that scene as a probe of the sensor's geometry and its cloud mask: what the
// products are scored against.
#pragma once

#include <map>
#include <string>
#include <tuple>

#include "skyprobe/bench/products_score.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe::test {

struct SimSpec {
    std::string time = "2004-02-19T20:00:00Z";
    WeatherPreset weather = WeatherPreset::clear;
    int width_px = 1200;
    int height_px = 800;
    std::uint64_t seed = 3;
    std::string strategy = "paper";
    double latitude_deg = 34.02;  // Los Angeles, the paper's roof
    double longitude_deg = -118.29;
};

struct SimProbe {
    Probe probe;              // as the pipeline made it
    Calibration calibration;  // the sensor's true calibration
    Probe truth;              // the scene's truth at the probe's time, in the sensor's geometry
    TruthCloudMask cloud_mask;
};

inline SimProbe simulate_probe(const SimSpec& spec) {
    SceneConfig scene;
    scene.site = {spec.latitude_deg, spec.longitude_deg, 100.0};
    scene.weather = spec.weather;
    scene.seed = spec.seed;
    scene.frozen_at = parse_iso8601(spec.time);
    SimRigConfig rig = SimRigConfig::with_size(spec.width_px, spec.height_px);
    rig.sensor.noise = false;
    ManualClock clock(parse_iso8601(spec.time));
    SimulatedCamera camera(scene, rig, clock);
    PipelineOptions options;
    options.strategy = spec.strategy;
    options.site = scene.site;
    SimProbe out;
    out.calibration = camera.true_calibration();
    out.probe = capture_probe(camera, out.calibration, options, clock).probe;
    const UtcTime t = *scene.frozen_at;
    const TruthImage truth = camera.render_truth(t);
    out.cloud_mask = camera.render_truth_cloud_mask(t);
    out.truth = bench::truth_as_probe(truth, out.cloud_mask, out.calibration, out.probe.metadata);
    return out;
}

// The same spec's probe once per test program: a 1200x800 capture takes seconds.
inline const SimProbe& shared_probe(const SimSpec& spec) {
    static std::map<std::tuple<std::string, int, int, int, std::uint64_t>, SimProbe> cache;
    const auto key = std::make_tuple(spec.time, static_cast<int>(spec.weather), spec.width_px, spec.height_px, spec.seed);
    auto it = cache.find(key);
    if (it == cache.end()) it = cache.emplace(key, simulate_probe(spec)).first;
    return it->second;
}

}  // namespace skyprobe::test
