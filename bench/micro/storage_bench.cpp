// Per-probe overhead of the archive (SHA-256, JPEG preview, catalog transaction, directory
// fsyncs) against the baseline of writing the EXR alone (write_probe_exr: temp, fsync, rename,
// fsync dir), both on the same disk in the same run. The budget: under 2% of the capture
// cycle (60 s by default).
//
// Run: storage_bench [--benchmark_...]; files go to $SKYPROBE_BENCH_DIR or ./storage-bench-tmp
// (a real disk: on tmpfs fsync is free and the numbers mean nothing).
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "skyprobe/storage/archive.hpp"

namespace {

namespace fs = std::filesystem;
using namespace skyprobe;

constexpr double kCaptureCycle_s = 60.0;

fs::path bench_dir(const char* name) {
    const char* env = std::getenv("SKYPROBE_BENCH_DIR");
    fs::path dir = fs::path(env ? env : "storage-bench-tmp") / name;
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

// A probe the size of the default simulated camera's (1200x800): sky, sun, black corners.
Probe bench_probe(int width_px, int height_px) {
    Probe p;
    p.width_px = width_px;
    p.height_px = height_px;
    p.rgb_cd_m2.resize(static_cast<std::size_t>(width_px) * static_cast<std::size_t>(height_px) * 3);
    p.validity.resize(static_cast<std::size_t>(width_px) * static_cast<std::size_t>(height_px));
    p.fisheye = {width_px / 2.0, height_px / 2.0, height_px / 2.0, 0.0};
    for (int y = 0; y < height_px; ++y)
        for (int x = 0; x < width_px; ++x) {
            const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px) + static_cast<std::size_t>(x);
            const double dx = x + 0.5 - p.fisheye.center_x_px, dy = y + 0.5 - p.fisheye.center_y_px;
            const double r = std::sqrt(dx * dx + dy * dy) / p.fisheye.radius_px;
            if (r > 1.0) {
                p.validity[i] = static_cast<std::uint8_t>(Validity::outside_image);
                continue;
            }
            // Some texture so ZIP compression does real work.
            const double cloud = 0.5 + 0.5 * std::sin(x * 0.07) * std::cos(y * 0.05 + x * 0.01);
            const bool sun = dx * dx + (dy + 100) * (dy + 100) < 16;
            const float v = sun ? 1.6e9f : static_cast<float>(2000.0 + 6000.0 * r + 3000.0 * cloud);
            p.rgb_cd_m2[i * 3] = v * 0.9f;
            p.rgb_cd_m2[i * 3 + 1] = v;
            p.rgb_cd_m2[i * 3 + 2] = v * 1.15f;
        }
    ProbeMetadata& m = p.metadata;
    m.capture_start = parse_iso8601("2026-12-13T10:15:00Z");
    m.capture_end = m.capture_start + std::chrono::seconds(50);
    m.site = {47.37, 8.54, 408.0};
    m.strategy = "predictive";
    m.calibration_id = "bench";
    m.camera = {"sim", "skyprobe", "Simulated DSLR", "SIM", true};
    m.sun = {150.0, 25.0, 25.03, 0.984};
    for (int i = 0; i < 5; ++i) {
        FrameRecord f;
        f.settings = {16.0, 1.0 / std::pow(8.0, i), 100};
        f.exposure_start = m.capture_start + std::chrono::seconds(10 * i);
        f.exposure_end = f.exposure_start + std::chrono::milliseconds(100);
        f.reason = "plan";
        m.frames.push_back(f);
    }
    return p;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Baseline and archive alternate inside one loop so both see the same disk and cache state.
void BM_StoreProbeVersusExrAlone(benchmark::State& state) {
    spdlog::set_level(spdlog::level::warn);
    const int width = static_cast<int>(state.range(0));
    const int height = width * 2 / 3;
    Probe probe = bench_probe(width, height);
    const fs::path baseline_dir = bench_dir("baseline");
    ArchiveOptions o;
    o.data_dir = bench_dir("archive");
    o.min_free_bytes = 0;
    Archive archive(o);
    double baseline_s = 0.0, store_s = 0.0;
    std::int64_t n = 0;
    for (auto _ : state) {
        probe.metadata.capture_start += std::chrono::seconds(60);
        probe.metadata.capture_end += std::chrono::seconds(60);
        const fs::path exr = baseline_dir / (format_compact_utc(probe.metadata.capture_start) + ".exr");
        auto t0 = std::chrono::steady_clock::now();
        write_probe_exr(probe, exr);
        baseline_s += seconds_since(t0);
        t0 = std::chrono::steady_clock::now();
        const ProbeRow row = archive.store_probe(probe);
        store_s += seconds_since(t0);
        benchmark::DoNotOptimize(row.id);
        ++n;
    }
    const double baseline_ms = 1e3 * baseline_s / n, store_ms = 1e3 * store_s / n;
    state.counters["exr_alone_ms"] = baseline_ms;
    state.counters["store_probe_ms"] = store_ms;
    state.counters["overhead_ms"] = store_ms - baseline_ms;
    state.counters["store_over_exr_ratio"] = store_ms / baseline_ms;
    state.counters["overhead_pct_of_60s_cycle"] = 100.0 * (store_ms - baseline_ms) / (1e3 * kCaptureCycle_s);
    state.counters["store_pct_of_60s_cycle"] = 100.0 * store_ms / (1e3 * kCaptureCycle_s);
    fs::remove_all(baseline_dir.parent_path());
}
BENCHMARK(BM_StoreProbeVersusExrAlone)->Arg(600)->Arg(1200)->Iterations(20)->Unit(benchmark::kMillisecond);

// The parts on their own, to see where the overhead goes.
void BM_PreviewJpeg(benchmark::State& state) {
    const Probe probe = bench_probe(1200, 800);
    for (auto _ : state) benchmark::DoNotOptimize(encode_preview_jpeg(probe, 512, 85).size());
}
BENCHMARK(BM_PreviewJpeg)->Unit(benchmark::kMillisecond);

void BM_Sha256OfExr(benchmark::State& state) {
    const fs::path dir = bench_dir("sha");
    const Probe probe = bench_probe(1200, 800);
    write_probe_exr(probe, dir / "p.exr");
    for (auto _ : state) benchmark::DoNotOptimize(sha256_file_hex(dir / "p.exr"));
    state.counters["exr_bytes"] = static_cast<double>(fs::file_size(dir / "p.exr"));
    fs::remove_all(dir.parent_path());
}
BENCHMARK(BM_Sha256OfExr)->Unit(benchmark::kMillisecond);

void BM_CatalogInsert(benchmark::State& state) {
    const fs::path dir = bench_dir("catalog");
    Catalog catalog(dir / "catalog.sqlite3");
    ProbeRow row;
    row.frame_count = 5;
    row.frames.resize(5);
    for (int i = 0; i < 5; ++i) row.frames[static_cast<std::size_t>(i)].index = i;
    std::int64_t i = 0;
    for (auto _ : state) {
        row.exr_path = "probes/" + std::to_string(i++) + ".exr";
        benchmark::DoNotOptimize(catalog.insert_probe(row));
    }
    fs::remove_all(dir.parent_path());
}
BENCHMARK(BM_CatalogInsert)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
