// The service's costs against what they must not disturb:
//  * per-probe overhead of archiving (EXR, JPEG preview, fsyncs, checksum, catalog row) vs the
//    capture cycle (the camera-bound time of a probe, and the 60 s interval) — target < 2%;
//  * the capture loop's own share of it now that a writer thread archives: the hand-off, against
//    the synchronous store it replaced, both measured in the same run on the same probe;
//  * /api/v1/status requests per second on loopback while the daemon captures — target >= 1000/s;
//  * the capture schedule's lateness (jitter) with and without concurrent EXR downloads.
#include <httplib.h>

#include <atomic>
#include <filesystem>
#include <random>
#include <thread>

#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/daemon/archive_writer.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/storage/archive.hpp"

namespace {

namespace fs = std::filesystem;
using namespace skyprobe;
using namespace skyprobe::daemon;

fs::path bench_dir(const std::string& tag) {
    const fs::path dir = fs::temp_directory_path() / ("skyprobe-service-bench-" + tag + "-" + std::to_string(getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

const Site kSite{47.3769, 8.5417, 408.0};

// One probe from a real pipeline run: the simulator's scattered sky, `width_px` wide (3:2), the
// paper's strategy and camera timings.
PipelineResult scattered_probe(int width_px) {
    spdlog::set_level(spdlog::level::warn);
    ManualClock clock(parse_iso8601("2026-06-21T10:00:00Z"));
    SceneConfig scene;
    scene.site = kSite;
    scene.weather = WeatherPreset::scattered;
    SimulatedCamera camera(scene, SimRigConfig::with_size(width_px, width_px * 2 / 3), clock);
    PipelineOptions options;
    options.site = kSite;
    options.strategy = "paper";
    return capture_probe(camera, camera.true_calibration(), options, clock);
}

// An archive in `dir` that never refuses for free space (the bench measures the writes).
ArchiveOptions bench_archive_options(const fs::path& dir) {
    ArchiveOptions archive_options;
    archive_options.data_dir = dir;
    archive_options.min_free_bytes = 1;
    return archive_options;
}

// Archiving one probe from a real pipeline run (simulator, the daemon's default 1200 x 800 frames
// and the paper's camera timings), compared with that probe's camera time.
void BM_ServiceOverheadPerProbe(benchmark::State& state) {
    const PipelineResult result = scattered_probe(static_cast<int>(state.range(0)));
    const fs::path dir = bench_dir("overhead");
    Archive archive(bench_archive_options(dir));
    Probe probe = result.probe;
    double store_s = 0.0;
    for (auto _ : state) {
        probe.metadata.capture_start += std::chrono::minutes(1);
        probe.metadata.capture_end += std::chrono::minutes(1);
        const auto t0 = std::chrono::steady_clock::now();
        benchmark::DoNotOptimize(archive.store_probe(probe));
        store_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    const double per_probe_s = store_s / static_cast<double>(state.iterations());
    state.counters["store_ms"] = per_probe_s * 1e3;
    state.counters["camera_cycle_s"] = result.capture_s;
    state.counters["probe_px"] = static_cast<double>(probe.width_px) * probe.height_px;
    state.counters["overhead_pct_of_camera_cycle"] = 100.0 * per_probe_s / result.capture_s;
    state.counters["overhead_pct_of_interval"] = 100.0 * per_probe_s / 60.0;
    state.counters["pipeline_cpu_ms"] = result.cpu.analysis_ms + result.cpu.merge_ms + result.cpu.demosaic_ms;
    fs::remove_all(dir);
}
BENCHMARK(BM_ServiceOverheadPerProbe)->Arg(1200)->Arg(2808)->Unit(benchmark::kMillisecond)->Iterations(8);
// The full 5616 x 3744 (21 MP) frame of the reference body: fewer iterations, each is ~10^8 bytes.
BENCHMARK(BM_ServiceOverheadPerProbe)->Arg(5616)->Unit(benchmark::kMillisecond)->Iterations(3);

// The capture loop's archiving cost before (store_probe on the loop) and after (the hand-off to
// the ArchiveWriter), same run, same probe, alternating in every iteration; and the writer's own
// time. The writer is left to finish before the next iteration, as it has a whole interval to.
void BM_ArchiveOnVersusOffTheLoop(benchmark::State& state) {
    const PipelineResult result = scattered_probe(static_cast<int>(state.range(0)));
    ManualClock clock(parse_iso8601("2026-06-21T10:00:00Z"));
    const fs::path dir = bench_dir("handoff");
    Archive archive(bench_archive_options(dir));
    double writer_s = 0.0;
    std::uint64_t stored = 0;
    ArchiveWriter writer([&archive](const Probe& p) { return archive.try_store_probe(p); },
                         [&](const ArchiveJob&, const StoreOutcome& o, double s) {
                             writer_s += s;  // the writer thread only; read after wait_until_idle
                             if (o.status == StoreStatus::stored) ++stored;
                         },
                         clock, 1);
    Probe probe = result.probe;
    double on_loop_s = 0.0;
    double handoff_s = 0.0;
    for (auto _ : state) {
        probe.metadata.capture_start += std::chrono::minutes(1);
        probe.metadata.capture_end += std::chrono::minutes(1);
        auto t0 = std::chrono::steady_clock::now();
        benchmark::DoNotOptimize(archive.store_probe(probe));  // before: the loop stores it itself
        on_loop_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

        probe.metadata.capture_start += std::chrono::minutes(1);
        probe.metadata.capture_end += std::chrono::minutes(1);
        state.PauseTiming();
        ArchiveJob job{probe, probe.metadata.capture_start, result.capture_s};  // the loop's own probe
        state.ResumeTiming();
        t0 = std::chrono::steady_clock::now();
        benchmark::DoNotOptimize(writer.submit(std::move(job)));  // after: only the hand-off
        handoff_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        state.PauseTiming();
        writer.wait_until_idle(std::chrono::minutes(10));
        state.ResumeTiming();
    }
    writer.close(std::chrono::minutes(10));
    const double n = static_cast<double>(state.iterations());
    const double before = on_loop_s / n;
    const double after = handoff_s / n;
    state.counters["loop_before_store_ms"] = before * 1e3;
    state.counters["loop_after_handoff_us"] = after * 1e6;
    state.counters["writer_ms"] = writer_s / n * 1e3;
    state.counters["after_over_before"] = after / before;
    state.counters["before_pct_of_camera_cycle"] = 100.0 * before / result.capture_s;
    state.counters["after_pct_of_camera_cycle"] = 100.0 * after / result.capture_s;
    state.counters["writer_pct_of_interval"] = 100.0 * writer_s / n / 60.0;
    state.counters["camera_cycle_s"] = result.capture_s;
    state.counters["stored"] = static_cast<double>(stored);
    fs::remove_all(dir);
}
BENCHMARK(BM_ArchiveOnVersusOffTheLoop)->Arg(1200)->Unit(benchmark::kMillisecond)->Iterations(8);
BENCHMARK(BM_ArchiveOnVersusOffTheLoop)->Arg(5616)->Unit(benchmark::kMillisecond)->Iterations(3);

// A running daemon on the simulator, in daylight: it captures every interval.
struct RunningService {
    fs::path dir;
    std::unique_ptr<Service> service;
    struct Setup {
        double speed = 60.0;
        double interval_s = 60.0;
        int width_px = 600;
        int http_worker_nice = HttpOptions{}.worker_nice;
        std::uint64_t download_bytes_per_s = 0;
    };
    RunningService(const std::string& tag, Setup setup) : dir(bench_dir(tag)) {
        spdlog::set_level(spdlog::level::warn);
        DaemonConfig c;
        c.site.site = kSite;
        c.camera.simulator.width_px = setup.width_px;
        c.camera.simulator.height_px = setup.width_px * 2 / 3;
        c.camera.simulator.timing = "modern";
        c.schedule.interval_s = setup.interval_s;
        c.clock.speed = setup.speed;
        c.clock.start = parse_iso8601("2026-06-21T10:00:30Z");
        c.storage.data_dir = dir / "data";
        c.storage.min_free_bytes = 1;
        c.http.listen = "127.0.0.1:0";
        c.http.worker_nice = setup.http_worker_nice;
        c.http.download_bytes_per_s = setup.download_bytes_per_s;
        ServiceOptions o;
        o.config = c;
        service = std::make_unique<Service>(std::move(o));
        service->start();
        while (service->catalog().totals().probes < 1) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ~RunningService() {
        service.reset();
        fs::remove_all(dir);
    }
};

void BM_StatusRequestsWhileCapturing(benchmark::State& state) {
    static std::unique_ptr<RunningService> running;
    if (state.thread_index() == 0) running = std::make_unique<RunningService>("status", RunningService::Setup{});
    // Other threads wait for the service: Google Benchmark starts all threads together.
    while (!running || !running->service) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    httplib::Client client("127.0.0.1", running->service->http_port());
    client.set_keep_alive(true);
    client.set_tcp_nodelay(true);
    std::int64_t failures = 0;
    const auto probes_before = running->service->catalog().totals().probes;
    for (auto _ : state) {
        auto r = client.Get("/api/v1/status");
        if (!r || r->status != 200) ++failures;
    }
    state.SetItemsProcessed(state.iterations());
    state.counters["failures"] = static_cast<double>(failures);
    state.counters["probes_during_run"] =
        static_cast<double>(running->service->catalog().totals().probes - probes_before);
    if (state.thread_index() == 0) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        running.reset();
    }
}
BENCHMARK(BM_StatusRequestsWhileCapturing)->Threads(2)->UseRealTime()->MinTime(3.0);

// The schedule's lateness (probe start - slot) in real time, as a real camera runs it: a 1x clock,
// 600 x 400 frames (a probe's CPU stays well inside the interval on a loaded 2-core machine), a
// probe every 5 s for 40 s (8 slots), with 0 or 2
// threads downloading the latest EXR over loopback as fast as they can.
// Args: downloaders, the HTTP threads' nice increment (0: the capture loop's own priority, as
// before they were lowered), the download cap in MB/s (0: none).
void BM_ScheduleJitter(benchmark::State& state) {
    const int downloaders = static_cast<int>(state.range(0));
    RunningService::Setup setup;
    setup.speed = 1.0;
    setup.interval_s = 5.0;
    setup.width_px = 600;
    setup.http_worker_nice = static_cast<int>(state.range(1));
    setup.download_bytes_per_s = static_cast<std::uint64_t>(state.range(2)) * 1000000u;
    constexpr auto kWindow = std::chrono::seconds(40);
    for (auto _ : state) {
        RunningService running("jitter" + std::to_string(downloaders), setup);
        std::atomic<bool> stop{false};
        std::atomic<std::uint64_t> bytes{0};
        std::vector<std::thread> threads;
        for (int i = 0; i < downloaders; ++i) {
            threads.emplace_back([&] {
                httplib::Client client("127.0.0.1", running.service->http_port());
                while (!stop) {
                    auto r = client.Get("/api/v1/probes/latest.exr");
                    if (r) bytes += r->body.size();
                }
            });
        }
        const auto before = running.service->metrics().schedule_lateness();
        const auto skipped_before = running.service->metrics().skipped_slots();
        const auto t0 = std::chrono::steady_clock::now();
        std::this_thread::sleep_for(kWindow);
        const auto after = running.service->metrics().schedule_lateness();
        const double window_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double download_mb = static_cast<double>(bytes) / 1e6;
        stop = true;
        for (auto& t : threads) t.join();
        const double real_per_clock = running.service->clock().real_seconds_per_clock_second();
        const double n = static_cast<double>(after.count - before.count);
        const double mean_clock_s = n > 0 ? (after.mean_s * static_cast<double>(after.count) -
                                             before.mean_s * static_cast<double>(before.count)) /
                                                n
                                          : 0.0;
        state.counters["slots"] = n;
        state.counters["lateness_mean_real_ms"] = mean_clock_s * real_per_clock * 1e3;
        state.counters["lateness_max_real_ms"] = after.max_s * real_per_clock * 1e3;
        state.counters["download_MB_per_s"] = download_mb / window_s;
        state.counters["skipped_slots"] =
            static_cast<double>(running.service->metrics().skipped_slots() - skipped_before);
    }
}
BENCHMARK(BM_ScheduleJitter)
    ->ArgNames({"downloaders", "nice", "cap_MBps"})
    ->Args({0, 10, 0})
    ->Args({2, 0, 0})
    ->Args({2, 10, 0})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
