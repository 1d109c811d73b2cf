// The libgphoto2 backend's own overhead per frame, against the PTP/IP emulator on loopback.
//
// BM_Gphoto2Capture reports, as its (manual) time, the wall time of Gphoto2Camera::capture()
// minus the time the emulator itself spent on the frame (exposure wait - zero here -, rendering
// the test scene, encoding the DNG): what is left is libgphoto2's PTP/IP traffic, the event loop,
// the download into memory, the delete, LibRaw decoding and the EXIF check. Target: < 50 ms.
// BM_LoopbackTransfer moves the same DNG bytes once over a loopback TCP connection (the floor
// for any transfer), and BM_DecodeRaw is the LibRaw decode alone, for the breakdown.
#include <benchmark/benchmark.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <thread>

#include <spdlog/spdlog.h>

#include "ptpip_emulator.hpp"
#include "skyprobe/capture/clock.hpp"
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

void BM_Gphoto2Capture(benchmark::State& state) {
    spdlog::set_level(spdlog::level::warn);
    use_temporary_home();
    emulator::EmulatorOptions options;
    options.real_seconds_per_exposure_second = 0.0;
    emulator::PtpIpEmulator emu(options, emulator::test_pattern_source(bench_pattern()));
    emu.start();
    Gphoto2Context context;
    auto clock = make_system_clock();
    Gphoto2Options backend;
    backend.port = emu.gphoto2_port();
    Gphoto2Camera camera(context, backend, *clock);
    double wall_total_s = 0.0;
    double emulator_total_s = 0.0;
    std::size_t bytes = 0;
    for (auto _ : state) {
        const auto t0 = std::chrono::steady_clock::now();
        const RawFrame frame = camera.capture({8.0, 0.01, 100});
        const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double emulator_s = emu.stats().last_capture_emulator_s;
        benchmark::DoNotOptimize(frame.cfa_dn.data());
        state.SetIterationTime(std::max(0.0, wall_s - emulator_s));
        wall_total_s += wall_s;
        emulator_total_s += emulator_s;
        bytes = frame.cfa_dn.size() * 2;
    }
    const double n = static_cast<double>(state.iterations());
    state.counters["wall_ms"] = 1e3 * wall_total_s / n;
    state.counters["emulator_ms"] = 1e3 * emulator_total_s / n;
    state.counters["raw_MB"] = static_cast<double>(bytes) / 1e6;
}
BENCHMARK(BM_Gphoto2Capture)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(20);

// The same DNG over loopback TCP, once per iteration: the transfer floor.
void BM_LoopbackTransfer(benchmark::State& state) {
    RawFrame frame = emulator::test_pattern_source(bench_pattern())({8.0, 0.01, 100});
    const std::vector<unsigned char> dng = encode_dng(frame);
    const int listener = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof addr;
    if (::bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(listener, 1) != 0 ||
        ::getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
        state.SkipWithError("cannot listen on loopback");
        return;
    }
    const int client = ::socket(AF_INET, SOCK_STREAM, 0);
    std::thread accept_thread;
    int server = -1;
    accept_thread = std::thread([&] { server = ::accept(listener, nullptr, nullptr); });
    if (::connect(client, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
        accept_thread.join();
        state.SkipWithError("cannot connect on loopback");
        return;
    }
    accept_thread.join();
    const int one = 1;
    ::setsockopt(server, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    std::vector<unsigned char> received(dng.size());
    for (auto _ : state) {
        std::thread writer([&] {
            std::size_t sent = 0;
            while (sent < dng.size()) {
                const ssize_t n = ::send(server, dng.data() + sent, dng.size() - sent, MSG_NOSIGNAL);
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
        benchmark::DoNotOptimize(received.data());
    }
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(dng.size()));
    ::close(client);
    ::close(server);
    ::close(listener);
}
BENCHMARK(BM_LoopbackTransfer)->Unit(benchmark::kMillisecond);

void BM_DecodeRaw(benchmark::State& state) {
    const RawFrame frame = emulator::test_pattern_source(bench_pattern())({8.0, 0.01, 100});
    const std::vector<unsigned char> dng = encode_dng(frame);
    for (auto _ : state) {
        const RawFrame decoded = decode_raw(dng, "bench.dng");
        benchmark::DoNotOptimize(decoded.cfa_dn.data());
    }
}
BENCHMARK(BM_DecodeRaw)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
