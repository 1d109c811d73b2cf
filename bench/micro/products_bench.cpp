// Serving a day's products: GET /api/v1/days/{date}?format=csv of a day with 1000 probes, read
// from the catalog alone (no EXR is opened) — target <= 50 ms — against GET /api/v1/status
// measured in the same run on the same daemon, alternating request by request. The JSON form of
// the same day (with its summary) and its series form (what the dashboard's chart loads) are timed
// and weighed beside them.
#include <httplib.h>

#include <chrono>
#include <filesystem>

#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include "skyprobe/daemon/service.hpp"
#include "skyprobe/storage/catalog.hpp"
#include "skyprobe/storage/paths.hpp"

namespace {

namespace fs = std::filesystem;
using namespace skyprobe;
using namespace skyprobe::daemon;
using Clock = std::chrono::steady_clock;

const Site kSite{47.3769, 8.5417, 408.0};
constexpr const char* kDate = "2026-06-21";

// Products shaped like a day's: every figure measured, the sun's colour and visibility, and some
// lower bounds and missing figures so the limits columns are not empty.
SkyProducts products_at(int k) {
    const double f = 1.0 + 0.001 * k;
    SkyProducts p;
    p.illuminance.ghi_lx = MeasuredValue::of(80000.0 * f);
    p.illuminance.dhi_lx = MeasuredValue::of(12000.0 * f, k % 7 == 0);
    p.illuminance.dni_lx = MeasuredValue::of(90000.0 * f);
    p.illuminance.dni_from_difference_lx = MeasuredValue::of(89000.0 * f);
    p.illuminance.dni_disagreement_fraction = MeasuredValue::of(-0.011);
    p.illuminance.vertical_lx = {MeasuredValue::of(9000.0 * f), MeasuredValue::of(30000.0 * f),
                                 MeasuredValue::of(52000.0 * f), MeasuredValue::of(11000.0 * f)};
    p.sun.azimuth_deg = MeasuredValue::of(100.0 + 0.1 * k);
    p.sun.elevation_deg = MeasuredValue::of(20.0 + 0.04 * k);
    p.sun.illuminance_lx = MeasuredValue::of(91000.0 * f);
    p.sun.solid_angle_sr = MeasuredValue::of(6.8e-5);
    p.sun.rgb = MeasuredRgb::of(Rgb{95000.0 * f, 91000.0 * f, 80000.0 * f});
    p.sun.ephemeris_offset_deg = MeasuredValue::of(0.02);
    p.sun.visible = MeasuredFlag::of(k % 5 != 0);
    p.sun.direct_share = MeasuredValue::of(0.97);
    p.sun.ephemeris_azimuth_deg = 100.0 + 0.1 * k;
    p.sun.ephemeris_elevation_deg = 20.0 + 0.04 * k;
    p.clouds.fraction =
        k % 3 == 0 ? MeasuredValue::not_available("no daylight colour to read") : MeasuredValue::of(0.1);
    return p;
}

// A data directory whose catalog holds `probes` probes of one local day, each with products.
void fill_catalog(const fs::path& data_dir, int probes) {
    fs::create_directories(data_dir);
    Catalog catalog(data_dir / kCatalogFileName);
    const UtcTime start = parse_iso8601("2026-06-21T04:00:00Z");
    for (int k = 0; k < probes; ++k) {
        ProbeRow row;
        row.capture_start = start + std::chrono::seconds(60 * k);
        row.capture_end = row.capture_start + std::chrono::seconds(50);
        row.site = kSite;
        row.strategy = "paper";
        row.flags = k % 11 == 0 ? std::vector<std::string>{"sun_clipped"} : std::vector<std::string>{};
        row.exr_path = probe_exr_relative_path(row.capture_start);
        const std::int64_t id = catalog.insert_probe(row);
        catalog.put_products(id, products_at(k), 20.0 + 0.04 * k, row.capture_end);
    }
}

double get_ms(httplib::Client& client, const std::string& path, std::size_t& bytes, std::int64_t& failures) {
    const auto t0 = Clock::now();
    auto r = client.Get(path);
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    if (!r || r->status != 200)
        ++failures;
    else
        bytes = r->body.size();
    return ms;
}

void BM_DaySeriesCsv(benchmark::State& state) {
    spdlog::set_level(spdlog::level::warn);
    const int probes = static_cast<int>(state.range(0));
    const fs::path dir = fs::temp_directory_path() / ("skyprobe-products-bench-" + std::to_string(getpid()));
    fs::remove_all(dir);
    fill_catalog(dir / "data", probes);
    DaemonConfig c;
    c.site.site = kSite;
    c.site.time_zone = "UTC";
    c.camera.simulator.width_px = 300;
    c.camera.simulator.height_px = 200;
    c.clock.speed = 1.0;
    c.clock.start = parse_iso8601("2026-06-21T23:30:00Z");  // night: the daemon sleeps, nothing is captured
    c.storage.data_dir = dir / "data";
    c.storage.min_free_bytes = 1;
    c.http.listen = "127.0.0.1:0";
    c.products.backfill_at_start = false;
    ServiceOptions o;
    o.config = c;
    auto service = std::make_unique<Service>(std::move(o));
    service->start();
    httplib::Client client("127.0.0.1", service->http_port());
    client.set_keep_alive(true);
    client.set_tcp_nodelay(true);
    double csv_ms = 0.0, json_ms = 0.0, series_ms = 0.0, status_ms = 0.0;
    std::size_t csv_bytes = 0, json_bytes = 0, series_bytes = 0, status_bytes = 0;
    std::int64_t failures = 0;
    const std::string day = std::string("/api/v1/days/") + kDate;
    for (auto _ : state) {
        status_ms += get_ms(client, "/api/v1/status", status_bytes, failures);
        csv_ms += get_ms(client, day + "?format=csv", csv_bytes, failures);
        json_ms += get_ms(client, day, json_bytes, failures);
        series_ms += get_ms(client, day + "?format=series", series_bytes, failures);
    }
    const double n = static_cast<double>(state.iterations());
    state.counters["csv_ms"] = csv_ms / n;
    state.counters["json_ms"] = json_ms / n;
    state.counters["status_ms"] = status_ms / n;
    state.counters["csv_over_status"] = csv_ms / status_ms;
    state.counters["csv_pct_of_50ms_target"] = 100.0 * (csv_ms / n) / 50.0;
    state.counters["csv_bytes"] = static_cast<double>(csv_bytes);
    state.counters["series_ms"] = series_ms / n;
    state.counters["json_bytes"] = static_cast<double>(json_bytes);
    state.counters["series_bytes"] = static_cast<double>(series_bytes);
    state.counters["failures"] = static_cast<double>(failures);
    service.reset();
    fs::remove_all(dir);
}
BENCHMARK(BM_DaySeriesCsv)->Arg(1000)->Unit(benchmark::kMillisecond)->Iterations(20);

}  // namespace

BENCHMARK_MAIN();
