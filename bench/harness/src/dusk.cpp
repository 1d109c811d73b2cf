#include "skyprobe/bench/dusk.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/sky_measure.hpp"

namespace skyprobe::bench {
namespace {

// One probe at `time` (predictive plans from a `paper` probe taken previous_probe_lead_s earlier,
// as the production rows do), scored and measured.
DuskRow dusk_probe(const SceneConfig& scene, UtcTime time, const std::string& strategy, const RunSettings& settings,
                   double min_valid_sky_fraction) {
    const bool predictive = strategy == "predictive";
    ManualClock clock(time - (predictive ? seconds_to_duration(settings.previous_probe_lead_s) : Duration{}));
    SimulatedCamera camera(scene, rig_for(settings), clock);
    const Calibration cal = camera.true_calibration();
    PipelineOptions options;
    options.strategy = strategy;
    options.limits = settings.limits;
    options.site = scene.site;
    if (predictive) {
        PipelineOptions first = options;
        first.strategy = "paper";
        options.previous = capture_probe(camera, cal, first, clock).summary;
        clock.sleep_until(time);
    }
    const PipelineResult r = capture_probe(camera, cal, options, clock);
    const SkyMetrics m = score_against_truth(r.probe, camera);
    const SkyMeasure measure = measure_sky(r.probe);
    DuskRow row;
    row.strategy = strategy;
    row.frames = static_cast<int>(r.probe.metadata.frames.size());
    for (const auto& f : r.probe.metadata.frames) {
        row.max_iso = std::max(row.max_iso, f.settings.iso);
        row.longest_exposure_s = std::max(row.longest_exposure_s, f.settings.shutter_s);
    }
    row.valid_sky_fraction = measure.valid_sky_fraction;
    if (m.sky_error_defined()) row.sky_rel_rms = m.sky_rel_rms;
    row.zenith_cd_m2 = measure.zenith_cd_m2;
    row.archived = measure.valid_sky_fraction >= min_valid_sky_fraction;
    row.flags = r.probe.metadata.flags;
    return row;
}

std::string printf_number(const char* format, double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, format, v);
    return buf;
}

}  // namespace

std::vector<DuskRow> run_dusk(const DuskSettings& dusk, const SceneSetup& setup, const RunSettings& settings) {
    if (!(dusk.step_deg > 0.0)) throw std::invalid_argument("dusk sweep: the elevation step must be positive");
    for (const auto& s : dusk.strategies) {
        if (s != "fixed" && s != "paper" && s != "predictive" && s != "bracket1")
            throw std::invalid_argument("dusk sweep: unknown strategy '" + s + "'");
    }
    std::vector<DuskRow> rows;
    for (const auto& weather_name : dusk.weathers) {
        SceneConfig scene;
        scene.site = setup.site;
        scene.weather = weather_preset_from_name(weather_name);  // throws naming an unknown preset
        std::vector<std::pair<double, bool>> elevations{{dusk.daytime_reference_deg, true}};
        const int steps = static_cast<int>(std::floor((dusk.highest_deg - dusk.lowest_deg) / dusk.step_deg + 1e-9));
        for (int k = 0; k <= steps; ++k) elevations.push_back({dusk.highest_deg - k * dusk.step_deg, false});
        for (const auto& [elevation_deg, reference] : elevations) {
            const UtcTime time = sun_crossing_on(setup.site, setup.date, elevation_deg, reference);
            for (const auto& strategy : dusk.strategies) {
                DuskRow row = dusk_probe(scene, time, strategy, settings, dusk.min_valid_sky_fraction);
                row.weather = weather_name;
                row.sun_elevation_deg = elevation_deg;
                row.daytime_reference = reference;
                spdlog::info(
                    "event=bench_dusk weather={} strategy={} sun_elevation_deg={} frames={} max_iso={} "
                    "longest_exposure_s={} valid_sky_fraction={:.4f} sky_rel_rms={} archived={}",
                    weather_name, strategy, elevation_deg, row.frames, row.max_iso, row.longest_exposure_s,
                    row.valid_sky_fraction, row.sky_rel_rms ? printf_number("%.5f", *row.sky_rel_rms) : "n/a",
                    row.archived);
                rows.push_back(std::move(row));
            }
        }
    }
    return rows;
}

std::string markdown_table(const std::vector<DuskRow>& rows) {
    std::ostringstream out;
    out << "| weather | sun deg | strategy | frames | max ISO | longest s | valid sky % | sky rel RMS % | zenith "
           "cd/m² | archived | flags |\n"
        << "|---|---:|---|---:|---:|---:|---:|---:|---:|---|---|\n";
    for (const auto& r : rows) {
        std::string flags;
        for (const auto& f : r.flags) flags += (flags.empty() ? "" : ",") + f;
        out << "| " << r.weather << " | " << printf_number("%+.0f", r.sun_elevation_deg)
            << (r.daytime_reference ? " (day)" : "") << " | " << r.strategy << " | " << r.frames << " | " << r.max_iso
            << " | " << printf_number("%g", r.longest_exposure_s) << " | "
            << printf_number("%.1f", 100.0 * r.valid_sky_fraction) << " | "
            << (r.sky_rel_rms ? printf_number("%.3f", 100.0 * *r.sky_rel_rms) : std::string("n/a")) << " | "
            << printf_number("%.3g", r.zenith_cd_m2) << " | " << (r.archived ? "archived" : "skipped") << " | "
            << (flags.empty() ? "none" : flags) << " |\n";
    }
    return out.str();
}

nlohmann::json to_json(const std::vector<DuskRow>& rows) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& r : rows) {
        out.push_back({{"weather", r.weather},
                       {"strategy", r.strategy},
                       {"sun_elevation_deg", r.sun_elevation_deg},
                       {"daytime_reference", r.daytime_reference},
                       {"frames", r.frames},
                       {"max_iso", r.max_iso},
                       {"longest_exposure_s", r.longest_exposure_s},
                       {"valid_sky_fraction", r.valid_sky_fraction},
                       {"sky_rel_rms", r.sky_rel_rms ? nlohmann::json(*r.sky_rel_rms) : nlohmann::json()},
                       {"zenith_cd_m2", r.zenith_cd_m2},
                       {"archived", r.archived},
                       {"flags", r.flags}});
    }
    return out;
}

}  // namespace skyprobe::bench
