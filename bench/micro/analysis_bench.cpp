// Frame analysis on the critical path: the strategy judges each 5616×3744 frame before choosing
// the next exposure, so the analysis must cost a small fraction of the frame's transfer time
// (the target: under 5%). Reported in ms per frame, against a plain read of the same buffer measured
// in the same run (both as the thread's CPU time, best of 10), and as a percentage of the
// simulator's paper-rig and modern-camera transfer times.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <ctime>
#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace {

constexpr int kWidth = 5616;
constexpr int kHeight = 3744;

skyprobe::Calibration bench_calibration() {
    skyprobe::Calibration c;
    c.id = "analysis-bench";
    c.width_px = kWidth;
    c.height_px = kHeight;
    c.fisheye = {kWidth / 2.0, kHeight / 2.0, 0.49 * kHeight, 0.0};
    return c;
}

const skyprobe::RawFrame& bench_frame() {
    static const skyprobe::RawFrame frame = [] {
        skyprobe::RawFrame f;
        f.width_px = kWidth;
        f.height_px = kHeight;
        f.black_level_dn = 128;
        f.cfa_dn.resize(static_cast<std::size_t>(kWidth) * kHeight);
        std::mt19937 rng(42);
        std::uniform_int_distribution<int> dn(0, 16380);
        for (auto& v : f.cfa_dn) v = static_cast<std::uint16_t>(dn(rng));
        return f;
    }();
    return frame;
}

const skyprobe::SkyMask& bench_mask() {
    static const skyprobe::SkyMask mask(bench_calibration(), kWidth, kHeight);
    return mask;
}

// The floor: one read of every sample in the frame (a max reduction in fixed blocks, which the
// compiler vectorises), no masking and no thresholds.
std::uint16_t memory_pass(const std::vector<std::uint16_t>& data) {
    constexpr std::size_t kBlock = 256;
    std::uint16_t mx = 0;
    std::size_t i = 0;
    for (; i + kBlock <= data.size(); i += kBlock) {
        std::uint16_t m = 0;
        for (std::size_t j = 0; j < kBlock; ++j) m = data[i + j] > m ? data[i + j] : m;
        mx = std::max(mx, m);
    }
    for (; i < data.size(); ++i) mx = std::max(mx, data[i]);
    return mx;
}

// This thread's CPU time: the machine is shared, and wall time would charge us for other processes.
double thread_cpu_s() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double min_time_s(int repeats, auto&& fn) {
    double best = 1e30;
    for (int r = 0; r < repeats; ++r) {
        const double t0 = thread_cpu_s();
        fn();
        best = std::min(best, thread_cpu_s() - t0);
    }
    return best;
}

void report(benchmark::State& state, double seconds_per_frame) {
    const auto& frame = bench_frame();
    const double memory_s = min_time_s(10, [&] { benchmark::DoNotOptimize(memory_pass(frame.cfa_dn)); });
    state.counters["ms_per_frame"] = seconds_per_frame * 1e3;
    state.counters["memory_pass_ms"] = memory_s * 1e3;
    state.counters["x_memory_pass"] = seconds_per_frame / memory_s;
    state.counters["pct_of_modern_transfer"] = 100.0 * seconds_per_frame / skyprobe::TimingProfile::modern().transfer_s;
    state.counters["pct_of_paper_transfer"] = 100.0 * seconds_per_frame / skyprobe::TimingProfile::paper().transfer_s;
    state.counters["sky_pixels"] = static_cast<double>(bench_mask().pixel_count());
}

void BM_AnalyzeFrame(benchmark::State& state) {
    const auto& frame = bench_frame();
    const auto& mask = bench_mask();
    const skyprobe::ExposureThresholds thresholds;
    for (auto _ : state) benchmark::DoNotOptimize(skyprobe::analyze_frame(frame, mask, thresholds));
    const double per_frame = min_time_s(10, [&] { benchmark::DoNotOptimize(analyze_frame(frame, mask, thresholds)); });
    report(state, per_frame);
}
BENCHMARK(BM_AnalyzeFrame)->Unit(benchmark::kMillisecond);

void BM_MemoryPass(benchmark::State& state) {
    const auto& frame = bench_frame();
    for (auto _ : state) benchmark::DoNotOptimize(memory_pass(frame.cfa_dn));
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) *
                            static_cast<std::int64_t>(frame.cfa_dn.size() * sizeof(std::uint16_t)));
}
BENCHMARK(BM_MemoryPass)->Unit(benchmark::kMillisecond);

// The per-pixel reference (mask lookup per pixel, branches): what the span kernel saves.
void BM_AnalyzeFrameReference(benchmark::State& state) {
    const auto& frame = bench_frame();
    const auto& mask = bench_mask();
    for (auto _ : state) benchmark::DoNotOptimize(skyprobe::analyze_frame_reference(frame, mask, {}));
}
BENCHMARK(BM_AnalyzeFrameReference)->Unit(benchmark::kMillisecond)->Iterations(2);

// Built once per frame geometry (the pipeline builds it once per probe).
void BM_BuildSkyMask(benchmark::State& state) {
    const auto c = bench_calibration();
    for (auto _ : state) benchmark::DoNotOptimize(skyprobe::SkyMask(c, kWidth, kHeight).pixel_count());
}
BENCHMARK(BM_BuildSkyMask)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
