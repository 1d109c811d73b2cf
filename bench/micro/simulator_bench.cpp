// Simulating one full-size (5616x3744) raw frame, against a plain memory pass over a frame of the
// same size measured in the same run. Target: under 2 s per frame on the 2-core reference machine.
#include <cstdint>
#include <vector>

#include <benchmark/benchmark.h>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/simulator.hpp"

namespace {

using namespace skyprobe;

const UtcTime kTime = parse_iso8601("2026-04-15T19:55:00Z");

SceneConfig scene(WeatherPreset w) {
    SceneConfig s;
    s.site = {33.98, -118.44, 30.0};
    s.weather = w;
    s.seed = 7;
    return s;
}

void simulate(benchmark::State& state, WeatherPreset w) {
    ManualClock clock(kTime);
    SimRigConfig rig;  // full size
    rig.render_threads = static_cast<int>(state.range(0));
    SimulatedCamera cam(scene(w), rig, clock);
    const ExposureSettings s{16.0, 1.0 / 125, 100};
    for (auto _ : state) {
        RawFrame f = cam.render_frame(s, kTime, kTime + seconds_to_duration(s.shutter_s));
        benchmark::DoNotOptimize(f.cfa_dn.data());
    }
    state.counters["megapixels"] = rig.width_px * rig.height_px / 1e6;
}

void BM_SimulateFrameClear(benchmark::State& state) { simulate(state, WeatherPreset::clear); }
void BM_SimulateFrameBroken(benchmark::State& state) { simulate(state, WeatherPreset::broken); }

void BM_TruthFrameBroken(benchmark::State& state) {
    ManualClock clock(kTime);
    SimRigConfig rig;
    rig.render_threads = static_cast<int>(state.range(0));
    SimulatedCamera cam(scene(WeatherPreset::broken), rig, clock);
    for (auto _ : state) {
        TruthImage t = cam.render_truth(kTime);
        benchmark::DoNotOptimize(t.rgb.data());
    }
}

// Baseline: allocate a frame of 16-bit samples and write every one from a read of a source
// frame (what any frame producer must at least do).
void BM_MemoryPassBaseline(benchmark::State& state) {
    const std::size_t n = 5616u * 3744u;
    std::vector<std::uint16_t> src(n, 1);
    for (auto _ : state) {
        std::vector<std::uint16_t> dst(n);
        for (std::size_t i = 0; i < n; ++i) dst[i] = static_cast<std::uint16_t>(src[i] + 1);
        benchmark::DoNotOptimize(dst.data());
    }
}

BENCHMARK(BM_MemoryPassBaseline)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SimulateFrameClear)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SimulateFrameBroken)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TruthFrameBroken)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
