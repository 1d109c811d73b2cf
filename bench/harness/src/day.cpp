#include "skyprobe/bench/day.hpp"

#include "skyprobe/bench/coverage.hpp"

#include <spdlog/spdlog.h>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

namespace skyprobe::bench {
namespace {

constexpr double kDayS = 86400.0;

// One strategy's day: its own clock, camera and previous probe, and the running sums.
struct StrategyDay {
    std::unique_ptr<ManualClock> clock;
    std::unique_ptr<SimulatedCamera> camera;
    std::optional<SkyRadianceSummary> previous;
    DayRow row;
    double sum_rms = 0.0, sum_ghi = 0.0, sum_sun = 0.0, sum_sampling = 0.0, sum_ghi_sampling = 0.0;
    double sum_no_sample = 0.0;
    int sun_probes = 0, sampling_probes = 0, ghi_sampling_probes = 0;
};

std::string describe_exposures(const std::vector<ExposureSettings>& settings) {
    std::string out;
    char f_number[16];
    for (const auto& s : settings) {
        std::snprintf(f_number, sizeof f_number, "f/%g ", s.f_number);
        if (!out.empty()) out += ';';
        out += f_number + format_shutter(s.shutter_s) + "s";
    }
    return out;
}

std::string describe_exposures(const std::vector<FrameRecord>& frames) {
    std::vector<ExposureSettings> settings;
    for (const auto& f : frames) settings.push_back(f.settings);
    return describe_exposures(settings);
}

DayProbe day_probe(const std::string& strategy, UtcTime slot, const Site& site, const PipelineResult& r,
                   const SkyMetrics& m) {
    DayProbe p;
    p.strategy = strategy;
    p.slot_utc = format_iso8601_utc(slot);
    p.sun_elevation_deg = sun_position(site, slot).elevation_deg;
    p.frames = static_cast<int>(r.probe.metadata.frames.size());
    p.capture_s = r.capture_s;
    if (m.sky_error_defined()) p.sky_rel_rms = m.sky_rel_rms;
    p.sun_energy_err = m.sun_energy_err;
    p.ghi_err = m.ghi_err;
    p.exposures = describe_exposures(r.probe.metadata.frames);
    p.flags = r.probe.metadata.flags;
    return p;
}

}  // namespace

DaySummary run_day(const DaySettings& day, const RunSettings& settings) {
    if (!(day.interval_s >= 10.0 && day.interval_s <= kDayS)) {
        throw std::invalid_argument("--interval must be between 10 and 86400 seconds, got " +
                                    std::to_string(day.interval_s));
    }
    const UtcTime midnight = parse_date(day.date);
    DaySummary summary;
    summary.date = day.date;
    summary.interval_s = day.interval_s;
    summary.latitude_deg = day.scene.site.latitude_deg;
    summary.longitude_deg = day.scene.site.longitude_deg;
    std::vector<StrategyDay> runs(day.strategies.size());
    for (std::size_t i = 0; i < runs.size(); ++i) {
        runs[i].clock = std::make_unique<ManualClock>(midnight);
        runs[i].camera = std::make_unique<SimulatedCamera>(day.scene, rig_for(settings), *runs[i].clock);
        runs[i].row.strategy = day.strategies[i];
    }
    const Calibration cal = runs.front().camera->true_calibration();
    for (double s = 0.0; s < kDayS; s += day.interval_s) {
        const UtcTime slot = midnight + seconds_to_duration(s);
        ++summary.slots;
        if (sun_position(day.scene.site, slot).elevation_deg < day.night_sun_elevation_deg) {
            ++summary.night_skipped;
            continue;
        }
        // One scene for every strategy: the bound is the scene's at the slot.
        const CoverageBound bound = coverage_bound_at(*runs.front().camera, slot, settings.limits);
        for (auto& run : runs) {
            run.clock->sleep_until(slot);  // a probe that overran its slot starts late, as the daemon would
            PipelineOptions options;
            options.strategy = run.row.strategy;
            options.limits = settings.limits;
            options.site = day.scene.site;
            options.previous = run.previous;
            const PipelineResult r = capture_probe(*run.camera, cal, options, *run.clock);
            run.previous = r.summary;
            const SkyMetrics m = score_against_truth(r.probe, *run.camera);
            summary.probes.push_back(day_probe(run.row.strategy, slot, day.scene.site, r, m));
            summary.probes.back().bound_frames = bound.frames;
            summary.probes.back().bound_exposures = describe_exposures(bound.chosen);
            run.row.total_bound_frames += bound.frames;
            ++run.row.probes;
            run.row.total_frames += static_cast<int>(r.probe.metadata.frames.size());
            run.row.total_capture_s += r.capture_s;
            run.row.total_cpu_ms += r.cpu.analysis_ms + r.cpu.merge_ms + r.cpu.demosaic_ms;
            // A probe without any valid sky sample has no sky error: it is counted, not averaged as 0.
            if (m.sky_error_defined()) {
                run.sum_rms += m.sky_rel_rms;
            } else {
                ++run.row.probes_without_valid_sky;
            }
            run.sum_no_sample += m.no_sample_fraction;
            run.sum_ghi += m.ghi_err;
            if (m.sun_energy_err) {
                run.sum_sun += *m.sun_energy_err;
                ++run.sun_probes;
            }
            if (m.sun_sampling_err) {
                run.sum_sampling += std::abs(*m.sun_sampling_err);
                ++run.sampling_probes;
            }
            if (m.ghi_sampling_err) {
                run.sum_ghi_sampling += std::abs(*m.ghi_sampling_err);
                ++run.ghi_sampling_probes;
            }
        }
        if (summary.slots % 60 == 0) {
            spdlog::info("event=bench_day_progress date={} slot={} of={}", day.date, summary.slots,
                         static_cast<int>(kDayS / day.interval_s));
        }
    }
    for (auto& run : runs) {
        const int with_sky = run.row.probes - run.row.probes_without_valid_sky;
        if (with_sky > 0) run.row.mean_sky_rel_rms = run.sum_rms / with_sky;
        if (run.row.probes > 0) {
            run.row.mean_ghi_err = run.sum_ghi / run.row.probes;
            run.row.mean_no_sample_fraction = run.sum_no_sample / run.row.probes;
        }
        if (run.sun_probes > 0) run.row.mean_sun_energy_err = run.sum_sun / run.sun_probes;
        if (run.sampling_probes > 0) run.row.mean_sun_sampling_abs_err = run.sum_sampling / run.sampling_probes;
        if (run.ghi_sampling_probes > 0)
            run.row.mean_ghi_sampling_abs_err = run.sum_ghi_sampling / run.ghi_sampling_probes;
        spdlog::info(
            "event=bench_day_strategy strategy={} probes={} frames={} bound_frames={} capture_s={:.1f} "
            "mean_sky_rel_rms={:.6f} "
            "probes_without_valid_sky={} mean_no_sample_fraction={:.6f} mean_sun_energy_err={} "
            "mean_sun_sampling_abs_err={} mean_ghi_err={:.6f} mean_ghi_sampling_abs_err={}",
            run.row.strategy, run.row.probes, run.row.total_frames, run.row.total_bound_frames,
            run.row.total_capture_s, run.row.mean_sky_rel_rms, run.row.probes_without_valid_sky,
            run.row.mean_no_sample_fraction,
            run.row.mean_sun_energy_err ? std::to_string(*run.row.mean_sun_energy_err) : "n/a",
            run.row.mean_sun_sampling_abs_err ? std::to_string(*run.row.mean_sun_sampling_abs_err) : "n/a",
            run.row.mean_ghi_err,
            run.row.mean_ghi_sampling_abs_err ? std::to_string(*run.row.mean_ghi_sampling_abs_err) : "n/a");
        summary.rows.push_back(run.row);
    }
    return summary;
}

}  // namespace skyprobe::bench
