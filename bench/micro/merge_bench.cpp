// Merge speed on a full-size 7-frame probe (5616x3744, 294 MB of raw input), against this machine's
// memory bandwidth measured in the same run (summing the same 294 MB on the same two threads).
//   merge_bench --benchmark_min_time=2s
// Targets: merge < 0.3 s, merge + calibrate + demosaic < 1 s, + EXR write < 1.5 s; a probe's sky
// products <= 5% of the merge's time (BM_Products over BM_Merge7Frames/1 in the same run, the geometry
// tables built once beforehand as the daemon builds them once per calibration); a lat-long export of
// the probe to 2048x1024 <= 0.2 s.
#include <benchmark/benchmark.h>

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <thread>
#include <vector>

#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/latlong.hpp"

namespace {

using namespace skyprobe;

constexpr int kWidth = 5616;
constexpr int kHeight = 3744;

Calibration bench_calibration() {
    Calibration c;
    c.id = "bench";
    c.width_px = kWidth;
    c.height_px = kHeight;
    c.fisheye = {kWidth / 2.0, kHeight / 2.0, kHeight / 2.0 - 8.0, 0.0};
    c.vignetting = {{4.0, {1.0, 0.0, -0.30, 0.0, -0.05}}, {16.0, {1.0, 0.0, -0.06}}};
    c.noise = {2.0, 8.0};
    c.nd_correction = {1000, 0, 0, 0, 1000, 0, 0, 0, 1000};
    return c;
}

struct Stack {
    Calibration calibration = bench_calibration();
    std::vector<RawFrame> frames;
};

// A 22-stop sky: a smooth gradient from the horizon to the zenith, and a sun disc near 1e10.
const Stack& stack() {
    static const Stack s = [] {
        Stack st;
        const auto& c = st.calibration;
        const std::vector<ExposureSettings> settings = {
            {4.0, 2.0, 100},          {4.0, 0.25, 100},          {4.0, 1.0 / 32.0, 100},   {16.0, 1.0 / 16.0, 100},
            {16.0, 1.0 / 128.0, 100}, {16.0, 1.0 / 1024.0, 100}, {16.0, 1.0 / 8192.0, 100}};
        std::vector<float> radiance(static_cast<std::size_t>(kWidth) * kHeight);
        std::vector<float> v4(radiance.size()), v16(radiance.size());
        for (int y = 0; y < kHeight; ++y) {
            for (int x = 0; x < kWidth; ++x) {
                const double dx = x + 0.5 - c.fisheye.center_x_px, dy = y + 0.5 - c.fisheye.center_y_px;
                const double rho = std::min(std::hypot(dx, dy) / c.fisheye.radius_px, 1.0);
                const double sun = std::hypot(dx - 600.0, dy + 400.0) < 12.0 ? 1.5e10 : 0.0;
                const std::size_t i = static_cast<std::size_t>(y) * kWidth + static_cast<std::size_t>(x);
                radiance[i] = static_cast<float>(5e3 * std::exp2(6.0 * rho + 3.0 * std::sin(x * 0.003)) + sun);
                v4[i] = static_cast<float>(c.vignetting_at(4.0, rho));
                v16[i] = static_cast<float>(c.vignetting_at(16.0, rho));
            }
        }
        for (const auto& s : settings) {
            RawFrame f;
            f.width_px = kWidth;
            f.height_px = kHeight;
            f.black_level_dn = 1024;
            f.white_level_dn = 15000;
            f.settings = s;
            f.cfa_dn.resize(radiance.size());
            const double factor = exposure_factor(s);
            const auto& v = s.f_number == 4.0 ? v4 : v16;
            for (std::size_t i = 0; i < radiance.size(); ++i) {
                const double dn = std::min(1024.0 + radiance[i] * factor * v[i], 15000.0);
                f.cfa_dn[i] = static_cast<std::uint16_t>(std::lround(dn));
            }
            st.frames.push_back(std::move(f));
        }
        return st;
    }();
    return s;
}

// Where the pipeline's sun region would be around the stack's disc: half the disc plus the 2 deg
// margin and 100 s of the sun's motion (pipeline.cpp), 2.69 deg at this radius's 20.7 px/deg.
SunRegion bench_sun_region(const Stack& s) {
    const auto& g = s.calibration.fisheye;
    return {g.center_x_px + 600.0, g.center_y_px - 400.0, g.radius_px * 2.69 / 90.0};
}

MergedMosaic merge(const Stack& s, MergeKernel kernel, std::optional<SunRegion> sun = std::nullopt) {
    MergeOptions o;
    o.kernel = kernel;
    o.sun_region = sun;
    StreamingMerger m(s.calibration, kWidth, kHeight, o);
    for (const auto& f : s.frames) {
        m.add(f);
    }
    return m.finish();
}

std::int64_t raw_bytes(const Stack& s) { return static_cast<std::int64_t>(s.frames.size()) * kWidth * kHeight * 2; }

// The bandwidth baseline: read all 294 MB once, two threads (what the merge must at least do).
void BM_MemoryBandwidthSum294MB(benchmark::State& state) {
    const Stack& s = stack();
    for (auto _ : state) {
        std::uint64_t sums[2] = {0, 0};
        auto run = [&](int half) {
            std::uint64_t acc = 0;
            for (const auto& f : s.frames) {
                const std::size_t n = f.cfa_dn.size() / 2;
                const std::uint16_t* p = f.cfa_dn.data() + static_cast<std::size_t>(half) * n;
                for (std::size_t i = 0; i < n; ++i) {
                    acc += p[i];
                }
            }
            sums[half] = acc;
        };
        std::thread t(run, 1);
        run(0);
        t.join();
        benchmark::DoNotOptimize(sums);
    }
    state.SetBytesProcessed(state.iterations() * raw_bytes(s));
}

void BM_Merge7Frames(benchmark::State& state) {
    const Stack& s = stack();
    const auto kernel = state.range(0) == 0 ? MergeKernel::scalar : MergeKernel::automatic;
    for (auto _ : state) {
        MergedMosaic m = merge(s, kernel);
        benchmark::DoNotOptimize(m.value.data());
    }
    state.SetBytesProcessed(state.iterations() * raw_bytes(s));
    state.SetLabel(state.range(0) == 0 ? "scalar" : (merge_avx2_available() ? "avx2" : "scalar(no avx2)"));
}

// The same with the sun's region (its pixels go through the scalar sun pass): the ratio to
// BM_Merge7Frames/1 in the same run is the region's cost.
void BM_Merge7FramesSunRegion(benchmark::State& state) {
    const Stack& s = stack();
    const SunRegion sun = bench_sun_region(s);
    for (auto _ : state) {
        MergedMosaic m = merge(s, MergeKernel::automatic, sun);
        benchmark::DoNotOptimize(m.value.data());
    }
    state.SetBytesProcessed(state.iterations() * raw_bytes(s));
    state.SetLabel(std::string(merge_avx2_available() ? "avx2" : "scalar(no avx2)") +
                   " + sun region r=" + std::to_string(static_cast<int>(sun.radius_px)) + " px");
}

void BM_MergeDevelop(benchmark::State& state) {
    const Stack& s = stack();
    const auto mode = state.range(0) == 0 ? DemosaicMode::half_size : DemosaicMode::full_size;
    for (auto _ : state) {
        const MergedMosaic m = merge(s, MergeKernel::automatic);
        Probe p = develop(m, s.calibration, mode, {});
        benchmark::DoNotOptimize(p.rgb_cd_m2.data());
    }
    state.SetLabel(mode == DemosaicMode::half_size ? "half_size" : "full_size");
}

void BM_MergeDevelopWriteExr(benchmark::State& state) {
    const Stack& s = stack();
    const auto path = std::filesystem::temp_directory_path() / ("merge_bench_" + std::to_string(::getpid()) + ".exr");
    for (auto _ : state) {
        const MergedMosaic m = merge(s, MergeKernel::automatic);
        Probe p = develop(m, s.calibration, DemosaicMode::half_size, {});
        write_probe_exr(p, path);
    }
    std::filesystem::remove(path);
    state.SetLabel("half_size float32 ZIP");
}

// The half-size probe of the stack, with a site and time so the sun and the clear sky have a place.
const Probe& developed_probe() {
    static const Probe p = [] {
        const Stack& s = stack();
        ProbeMetadata meta;
        meta.site = {34.02, -118.29, 100.0};
        meta.sun_reference_time = meta.sky_reference_time = parse_iso8601("2004-02-19T20:00:00Z");
        meta.sun = sun_position(meta.site, meta.sun_reference_time);
        return develop(merge(s, MergeKernel::automatic), s.calibration, DemosaicMode::half_size, meta);
    }();
    return p;
}

void BM_ProductsGeometryTables(benchmark::State& state) {
    const Probe& p = developed_probe();
    for (auto _ : state) {
        const ProbeGeometry g = ProbeGeometry::of(p, stack().calibration);
        benchmark::DoNotOptimize(g.size());
    }
    state.SetLabel("once per calibration");
}

void BM_Products(benchmark::State& state) {
    const Probe& p = developed_probe();
    const ProbeGeometry g = ProbeGeometry::of(p, stack().calibration);
    for (auto _ : state) {
        const SkyProducts products = compute_products(p, g);
        benchmark::DoNotOptimize(products.illuminance.ghi_lx.value);
    }
    state.SetLabel(std::to_string(p.width_px) + "x" + std::to_string(p.height_px) + " probe, clouds included");
}

void BM_LatLong2048(benchmark::State& state) {
    const Probe& p = developed_probe();
    const ProbeGeometry g = ProbeGeometry::of(p, stack().calibration);
    LatLongOptions o;
    o.sun = state.range(0) == 0 ? SunInMap::keep : SunInMap::remove;
    for (auto _ : state) {
        const LatLongMap m = make_latlong(p, g, o);
        benchmark::DoNotOptimize(m.rgb.data());
    }
    state.SetLabel(state.range(0) == 0 ? "sun kept" : "sun removed");
}

BENCHMARK(BM_ProductsGeometryTables)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK(BM_Products)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime()->MinTime(1.0);
BENCHMARK(BM_LatLong2048)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime()->MinTime(1.0);
BENCHMARK(BM_MemoryBandwidthSum294MB)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK(BM_Merge7Frames)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_Merge7FramesSunRegion)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_MergeDevelop)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_MergeDevelopWriteExr)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
