// Costs of the capture core per probe: DNG encode/decode of a full 5616x3744 frame against a
// plain copy of the same bytes (the floor any writer pays), and the sun ephemeris.
#include <benchmark/benchmark.h>

#include <cstring>
#include <random>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/raw_io.hpp"

namespace {

skyprobe::RawFrame full_frame() {
    skyprobe::RawFrame f;
    f.width_px = 5616;
    f.height_px = 3744;
    f.cfa_dn.resize(static_cast<std::size_t>(f.width_px) * static_cast<std::size_t>(f.height_px));
    std::mt19937 rng(1);
    for (auto& v : f.cfa_dn) {
        v = static_cast<std::uint16_t>((rng() & 4095u) * 4u);
    }
    f.black_level_dn = 256;
    f.white_level_dn = 16380;
    f.settings = {16.0, 1.0 / 8000, 100};
    f.exposure_start = skyprobe::parse_iso8601("2026-12-13T10:15:00Z");
    f.exposure_end = f.exposure_start;
    f.camera = {"sim", "skyprobe", "SimCam", "S1", true};
    return f;
}

void BM_CopyFrameBytes(benchmark::State& state) {
    const auto f = full_frame();
    std::vector<unsigned char> out(f.cfa_dn.size() * 2);
    for (auto _ : state) {
        std::memcpy(out.data(), f.cfa_dn.data(), out.size());
        benchmark::DoNotOptimize(out.data());
        benchmark::ClobberMemory();
    }
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(out.size()));
}
BENCHMARK(BM_CopyFrameBytes)->Unit(benchmark::kMillisecond);

void BM_EncodeDng(benchmark::State& state) {
    const auto f = full_frame();
    for (auto _ : state) {
        auto bytes = skyprobe::encode_dng(f);
        benchmark::DoNotOptimize(bytes.data());
    }
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) *
                            static_cast<std::int64_t>(f.cfa_dn.size() * 2));
}
BENCHMARK(BM_EncodeDng)->Unit(benchmark::kMillisecond);

void BM_DecodeRaw(benchmark::State& state) {
    const auto bytes = skyprobe::encode_dng(full_frame());
    for (auto _ : state) {
        auto frame = skyprobe::decode_raw(bytes, "bench.dng");
        benchmark::DoNotOptimize(frame.cfa_dn.data());
    }
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(bytes.size()));
}
BENCHMARK(BM_DecodeRaw)->Unit(benchmark::kMillisecond);

void BM_SunPosition(benchmark::State& state) {
    const skyprobe::Site site{39.742476, -105.1786, 1830.14};
    auto t = skyprobe::parse_iso8601("2026-12-13T10:15:00Z");
    for (auto _ : state) {
        benchmark::DoNotOptimize(skyprobe::sun_position(site, t));
        t += std::chrono::seconds(1);
    }
}
BENCHMARK(BM_SunPosition)->Unit(benchmark::kMicrosecond);

void BM_NextSunrise(benchmark::State& state) {
    const skyprobe::Site site{39.742476, -105.1786, 1830.14};
    const auto t = skyprobe::parse_iso8601("2026-12-13T10:15:00Z");
    for (auto _ : state) {
        benchmark::DoNotOptimize(skyprobe::next_sun_crossing(site, t, -0.8333, true));
    }
}
BENCHMARK(BM_NextSunrise)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
