// The libgphoto2 backend's own overhead per frame, against the PTP/IP emulator on loopback.
//
// BM_Gphoto2Capture (the same settings every frame) and BM_Gphoto2Bracket (a new shutter every
// frame, as in a probe) report, as their (manual) time, the wall time of Gphoto2Camera::capture()
// minus the time the emulator itself spent on the frame (exposure wait - zero here -, rendering
// the test scene, encoding the DNG): what is left is libgphoto2's PTP/IP traffic, the event loop,
// the download into memory, the delete, LibRaw decoding and the EXIF check. Target: < 50 ms.
// Counters: the per-step breakdown (Gphoto2FrameTiming; wait_ms includes the emulator's
// rendering), and x_loopback = overhead / the same DNG's loopback TCP transfer measured in the same
// run (loopback_ms). BM_LoopbackTransfer is that floor on its own, BM_DecodeRaw the LibRaw decode.
#include <benchmark/benchmark.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <thread>

#include <spdlog/spdlog.h>

#include "skyprobe/capture/ptpip_emulator.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/gphoto2_camera.hpp"
#include "skyprobe/capture/raw_io.hpp"

namespace {

using namespace skyprobe;

// A full-size frame would measure LibRaw more than the backend; 2000 x 1333 (~5 MB DNG) is a
// realistic transfer while keeping the run short.
constexpr int kWidthPx = 2000;
constexpr int kHeightPx = 1333;

emulator::TestPattern bench_pattern() {
    emulator::TestPattern p;
    p.width_px = kWidthPx;
    p.height_px = kHeightPx;
    return p;
}

void use_temporary_home() {
    static const std::string home = [] {
        std::string pattern = (std::filesystem::temp_directory_path() / "skyprobe-gphoto2-bench-XXXXXX").string();
        if (!::mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
        ::setenv("HOME", pattern.c_str(), 1);
        return pattern;
    }();
}

// One connected loopback TCP pair with Nagle off on the sending side, as the emulator has it.
struct LoopbackPair {
    int listener = -1;
    int client = -1;
    int server = -1;
    LoopbackPair() {
        listener = ::socket(AF_INET, SOCK_STREAM, 0);
        sockaddr_in addr{};
        addr.sin_family = AF_INET;
        addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        socklen_t len = sizeof addr;
        if (::bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(listener, 1) != 0 ||
            ::getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
            throw std::runtime_error("cannot listen on loopback");
        }
        client = ::socket(AF_INET, SOCK_STREAM, 0);
        std::thread accept_thread([&] { server = ::accept(listener, nullptr, nullptr); });
        const int rc = ::connect(client, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
        accept_thread.join();
        if (rc != 0 || server < 0) throw std::runtime_error("cannot connect on loopback");
        const int one = 1;
        ::setsockopt(server, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    }
    ~LoopbackPair() {
        for (const int fd : {client, server, listener}) {
            if (fd >= 0) ::close(fd);
        }
    }
    LoopbackPair(const LoopbackPair&) = delete;
    LoopbackPair& operator=(const LoopbackPair&) = delete;

    // Moves `data` from server to client once; returns the real seconds it took.
    double transfer(const std::vector<unsigned char>& data, std::vector<unsigned char>& received) const {
        received.resize(data.size());
        const auto t0 = std::chrono::steady_clock::now();
        std::thread writer([&] {
            std::size_t sent = 0;
            while (sent < data.size()) {
                const ssize_t n = ::send(server, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
                if (n <= 0) return;
                sent += static_cast<std::size_t>(n);
            }
        });
        std::size_t got = 0;
        while (got < received.size()) {
            const ssize_t n = ::recv(client, received.data() + got, received.size() - got, 0);
            if (n <= 0) break;
            got += static_cast<std::size_t>(n);
        }
        writer.join();
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
};

std::vector<unsigned char> bench_dng() {
    return encode_dng(emulator::test_pattern_source(bench_pattern())({8.0, 0.01, 100}));
}

// The same-run baseline: the median of a few loopback transfers of the bench's DNG.
double loopback_baseline_s() {
    const auto dng = bench_dng();
    LoopbackPair pair;
    std::vector<unsigned char> received;
    std::vector<double> times;
    for (int i = 0; i < 15; ++i) times.push_back(pair.transfer(dng, received));
    std::sort(times.begin(), times.end());
    return times[times.size() / 2];
}

// Frames through Gphoto2Camera::capture(); the iteration time is the wall time minus the time the
// emulator itself spent on the frame (rendering and DNG encoding; no exposure wait here).
// `shutters_s` cycle from frame to frame: one value is a repeated frame (nothing to rewrite), several
// are a bracket (the shutter widget is written every frame, as in a probe).
void run_capture_bench(benchmark::State& state, const std::vector<double>& shutters_s) {
    spdlog::set_level(spdlog::level::warn);
    use_temporary_home();
    const double baseline_s = loopback_baseline_s();
    emulator::EmulatorOptions options;
    options.real_seconds_per_exposure_second = 0.0;
    emulator::PtpIpEmulator emu(options, emulator::test_pattern_source(bench_pattern()));
    emu.start();
    Gphoto2Context context;
    auto clock = make_system_clock();
    Gphoto2Options backend;
    backend.port = emu.gphoto2_port();
    backend.frame_width_px = kWidthPx;
    backend.frame_height_px = kHeightPx;
    Gphoto2Camera camera(context, backend, *clock);
    camera.capture({8.0, shutters_s.front(), 100});  // first frame writes every widget: not what is measured
    double wall_total_s = 0.0;
    double emulator_total_s = 0.0;
    Gphoto2FrameTiming sum;
    std::size_t bytes = 0;
    std::size_t n = 0;
    for (auto _ : state) {
        const double shutter_s = shutters_s[n++ % shutters_s.size()];
        const auto t0 = std::chrono::steady_clock::now();
        const RawFrame frame = camera.capture({8.0, shutter_s, 100});
        const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double emulator_s = emu.stats().last_capture_emulator_s;
        benchmark::DoNotOptimize(frame.cfa_dn.data());
        state.SetIterationTime(std::max(0.0, wall_s - emulator_s));
        wall_total_s += wall_s;
        emulator_total_s += emulator_s;
        const Gphoto2FrameTiming t = camera.last_frame_timing();
        sum.settings_s += t.settings_s;
        sum.trigger_s += t.trigger_s;
        sum.wait_s += t.wait_s;
        sum.download_s += t.download_s;
        sum.delete_s += t.delete_s;
        sum.decode_s += t.decode_s;
        sum.widgets_written += t.widgets_written;
        bytes = frame.cfa_dn.size() * 2;
    }
    const double frames = static_cast<double>(state.iterations());
    const double overhead_s = (wall_total_s - emulator_total_s) / frames;
    state.counters["wall_ms"] = 1e3 * wall_total_s / frames;
    state.counters["emulator_ms"] = 1e3 * emulator_total_s / frames;
    state.counters["overhead_ms"] = 1e3 * overhead_s;
    state.counters["loopback_ms"] = 1e3 * baseline_s;
    state.counters["x_loopback"] = overhead_s / baseline_s;
    state.counters["settings_ms"] = 1e3 * sum.settings_s / frames;
    state.counters["trigger_ms"] = 1e3 * sum.trigger_s / frames;
    state.counters["wait_ms"] = 1e3 * sum.wait_s / frames;  // includes the emulator's rendering
    state.counters["download_ms"] = 1e3 * sum.download_s / frames;
    state.counters["delete_ms"] = 1e3 * sum.delete_s / frames;
    state.counters["decode_ms"] = 1e3 * sum.decode_s / frames;
    state.counters["widgets_per_frame"] = sum.widgets_written / frames;
    state.counters["raw_MB"] = static_cast<double>(bytes) / 1e6;
}

void BM_Gphoto2Capture(benchmark::State& state) { run_capture_bench(state, {0.01}); }
BENCHMARK(BM_Gphoto2Capture)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(20);

void BM_Gphoto2Bracket(benchmark::State& state) { run_capture_bench(state, {0.01, 0.1, 0.8}); }
BENCHMARK(BM_Gphoto2Bracket)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(21);

// The same DNG over loopback TCP, once per iteration: the transfer floor.
void BM_LoopbackTransfer(benchmark::State& state) {
    const auto dng = bench_dng();
    LoopbackPair pair;
    std::vector<unsigned char> received;
    for (auto _ : state) {
        pair.transfer(dng, received);
        benchmark::DoNotOptimize(received.data());
    }
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(dng.size()));
}
BENCHMARK(BM_LoopbackTransfer)->Unit(benchmark::kMillisecond);

void BM_DecodeRaw(benchmark::State& state) {
    const std::vector<unsigned char> dng = bench_dng();
    for (auto _ : state) {
        const RawFrame decoded = decode_raw(dng, "bench.dng");
        benchmark::DoNotOptimize(decoded.cfa_dn.data());
    }
}
BENCHMARK(BM_DecodeRaw)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
