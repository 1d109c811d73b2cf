// `skyprobe bench`: scenes x strategies on the simulator with ground truth, printed as a Markdown
// table and written as CSV, JSON and a run-time-against-error plot; `--day` a whole simulated day;
// `--frames-out` a scene's raw frames for the peer tools; `--score` one file against a truth.
#include <spdlog/spdlog.h>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "skyprobe/bench/day.hpp"
#include "skyprobe/bench/dusk.hpp"
#include "skyprobe/bench/machine.hpp"
#include "skyprobe/bench/plot.hpp"
#include "skyprobe/bench/report.hpp"
#include "skyprobe/bench/run.hpp"
#include "skyprobe/bench/score.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "commands.hpp"
#include "log_to_stderr.hpp"
#include "skyprobe/base/options.hpp"
#include "gain_options.hpp"

namespace skyprobe::cli {
namespace {

namespace fs = std::filesystem;
using namespace skyprobe::bench;

const char* kUsage = R"(usage: skyprobe bench [--quick] [--out DIR] [--size WxH] [--scenes a,b,...]
                      [--strategies a,b,...] [--no-hat] [--timing paper|modern] [--keep-probes]
                      [--max-exposure S] [--max-iso N] [--long-exposure-cap S]
                      [--dusk [--strategies a,b,...]]
                      [--env-map FILE.exr [--env-rotate DEG] [--env-scale X]]
                      [--day YYYY-MM-DD [--interval S] [--lat DEG] [--lon DEG] [--weather PRESET]]
       skyprobe bench --frames-out DIR [--scene NAME] [--strategy NAME] [--size WxH]
       skyprobe bench --score FILE --truth truth.exr --calibration calibration.json --scene-json scene.json
                      [--sampled-truth FILE] [--fit-scale] [--flat-field-f-number N] [--tool NAME] [--seconds S]

Runs every scene with every strategy (fixed, paper, predictive, bracket1) merged with the
production inverse-variance weights, plus a hat-weighted (Debevec-style) reference row on the
bracket1 frames. The sun's energy (disc + 5 deg) is scored against the truth sampled on the CFA and
developed like the probe (sun_energy_err: the merge's and the strategy's error); sun_sampling_err is
that sampled truth against the scene's (what the Bayer sampling of a small disc costs, common to
every strategy and tool). --score takes it from --sampled-truth, by default truth_sampled.exr next
to --truth (bench --frames-out writes both). Capture time comes from a simulated clock (nothing is
waited). --quick: 600x400 frames and four scenes (CI smoke). The full run uses 5616x3744 frames.
--dusk sweeps the sun from +6 to -8 degrees in 1-degree steps on a clear and an overcast evening
(paper and predictive unless --strategies, ISO up to 3200 unless --max-iso), with a daytime
reference probe at 30 degrees: frames, ISO, longest exposure, valid sky share, sky error, and
whether the daemon would archive the probe or skip it as sky_unmeasurable (under 50% valid).
--day runs one probe per strategy (fixed, paper, predictive unless --strategies) every --interval
seconds while the sun is above -6 degrees, at 600x400 unless --size; --out DIR adds day_probes.csv.
scenes: clear_high_sun clear_low_sun hazy scattered_sun_out sun_behind_cloud overcast twilight
        fast_clouds sun_too_bright env_map (only with --env-map)
)";

std::vector<std::string> split_list(const std::string& text) {
    std::vector<std::string> out;
    std::stringstream ss(text);
    std::string item;
    while (std::getline(ss, item, ',')) {
        if (!item.empty()) out.push_back(item);
    }
    return out;
}

std::pair<int, int> parse_size(const std::string& text) {
    const auto x = text.find('x');
    int w = 0, h = 0;
    try {
        if (x != std::string::npos && x > 0) {
            std::size_t used_w = 0, used_h = 0;
            w = std::stoi(text.substr(0, x), &used_w);
            h = std::stoi(text.substr(x + 1), &used_h);
            if (used_w != x || used_h != text.size() - x - 1) w = h = 0;
        }
    } catch (const std::exception&) {
        w = h = 0;
    }
    if (w < 64 || h < 64 || w > 20000 || h > 20000 || (w % 2) || (h % 2)) {
        throw UsageError("--size: '" + text + "' is not WIDTHxHEIGHT with even sides of 64..20000 pixels");
    }
    return {w, h};
}

TimingProfile parse_timing(const std::string& name) {
    if (name == "paper") return TimingProfile::paper();
    if (name == "modern") return TimingProfile::modern();
    throw UsageError("--timing: '" + name + "' is not one of paper, modern");
}

void validate_strategies(const std::vector<std::string>& names) {
    for (const auto& n : names) {
        if (!is_strategy_name(n)) {
            throw UsageError("--strategies: '" + n + "' is not one of " + strategy_name_list());
        }
    }
}

int run_score(const Options& o) {
    const Calibration cal = load_calibration(o.require("--calibration"));
    std::ifstream scene_in(o.require("--scene-json"));
    if (!scene_in) throw UsageError("--scene-json: cannot read " + o.require("--scene-json"));
    const auto scene = nlohmann::json::parse(scene_in);
    const SkyDirection sun{scene.at("sun_azimuth_deg").get<double>(), scene.at("sun_elevation_deg").get<double>()};
    ScoreFileOptions so;
    so.fit_global_scale = o.flag("--fit-scale");
    so.flat_field_f_number = o.number("--flat-field-f-number", 0.0);
    const fs::path truth = o.require("--truth");
    const fs::path sampled =
        o.has("--sampled-truth") ? fs::path(o.require("--sampled-truth")) : sampled_truth_next_to(truth);
    if (!fs::exists(sampled)) {
        throw UsageError("--sampled-truth: " + sampled.string() +
                         " does not exist (bench --frames-out writes it next to truth.exr)");
    }
    const SkyMetrics m = score_file(o.require("--score"), truth, sampled, cal, sun, so);
    BenchRow row;
    row.scene = scene.value("scene", std::string("file"));
    row.strategy = o.get_or("--tool", "file");
    row.merge = row.strategy;
    row.frames = static_cast<int>(scene.value("frames", nlohmann::json::array()).size());
    row.cpu_ms.merge = 1000.0 * o.number("--seconds", 0.0);  // the tool's wall time, all stages
    row.metrics = m;
    std::cout << to_json(row).dump() << "\n";
    return 0;
}

int run_frames_out(const Options& o, const RunSettings& settings, const SceneSetup& setup) {
    const auto scenes = make_scenes({o.get_or("--scene", "clear_high_sun")}, setup);
    const std::string strategy = o.get_or("--strategy", "paper");
    validate_strategies({strategy});
    const int n = dump_frames(scenes.front(), strategy, settings, o.require("--frames-out"));
    std::cout << "{\"frames\":" << n << ",\"dir\":" << nlohmann::json(o.require("--frames-out")).dump() << "}\n";
    return 0;
}

std::vector<PlotPoint> plot_points(const std::vector<BenchRow>& rows) {
    std::vector<PlotPoint> points;
    for (const auto& r : rows) {
        if (!r.metrics.sky_error_defined()) continue;  // no valid sky sample: no error to plot
        const std::string series = r.merge == "inverse_variance" ? r.strategy : r.strategy + "+" + r.merge;
        points.push_back({series, r.scene, r.capture_s + r.cpu_ms.total() / 1000.0, r.metrics.sky_rel_rms});
    }
    return points;
}

}  // namespace

int cmd_bench(const Args& args) {
    const auto parsed = parse_command_line(args,
                                           {"--out",
                                            "--size",
                                            "--scenes",
                                            "--strategies",
                                            "--timing",
                                            "--env-map",
                                            "--env-rotate",
                                            "--env-scale",
                                            "--day",
                                            "--interval",
                                            "--lat",
                                            "--lon",
                                            "--weather",
                                            "--seed",
                                            "--frames-out",
                                            "--scene",
                                            "--strategy",
                                            "--score",
                                            "--truth",
                                            "--sampled-truth",
                                            "--calibration",
                                            "--scene-json",
                                            "--flat-field-f-number",
                                            "--tool",
                                            "--seconds",
                                            "--max-exposure",
                                            "--max-iso",
                                            "--long-exposure-cap"},
                                           {"--quick", "--no-hat", "--keep-probes", "--fit-scale", "--dusk"}, kUsage);
    if (!parsed) return 0;
    const Options& o = *parsed;
    log_to_stderr("skyprobe-bench");
    if (o.has("--score")) return run_score(o);

    const bool quick = o.flag("--quick");
    RunSettings settings;
    const bool day_mode = o.has("--day");
    const bool dusk_mode = o.flag("--dusk");
    const std::string default_size = quick || day_mode || dusk_mode ? "600x400" : "5616x3744";
    std::tie(settings.width_px, settings.height_px) = parse_size(o.get_or("--size", default_size));
    settings.timing = parse_timing(o.get_or("--timing", "paper"));
    settings.keep_probes = o.flag("--keep-probes");
    settings.limits.max_exposure_s = o.number("--max-exposure", settings.limits.max_exposure_s);
    if (dusk_mode) {
        // The sweep is about what gained frames can still measure: ISO up to the daemon's default.
        settings.limits.max_iso = kDefaultMaxIso;
    }
    apply_gain_options(o, settings.limits);

    SceneSetup setup;
    setup.site.latitude_deg = o.number("--lat", setup.site.latitude_deg);
    setup.site.longitude_deg = o.number("--lon", setup.site.longitude_deg);
    if (o.has("--env-map")) {
        setup.env_map =
            EnvironmentMapSource{o.require("--env-map"), o.number("--env-rotate", 0.0), o.number("--env-scale", 1.0)};
    }
    if (o.has("--frames-out")) return run_frames_out(o, settings, setup);

    const fs::path out_dir = o.get_or("--out", "");
    if (!out_dir.empty()) {
        fs::create_directories(out_dir);
        if (!day_mode && !dusk_mode) require_plot_module();  // fail now, not after the whole matrix has run
    }
    const fs::path scratch = out_dir.empty() ? fs::temp_directory_path() : out_dir;
    settings.scratch_dir = settings.keep_probes ? scratch / "probes" : scratch;
    fs::create_directories(settings.scratch_dir);

    const MachineInfo machine = probe_machine();
    const BuildInfo build = this_build();
    nlohmann::json report{{"machine", to_json(machine)},
                          {"build", to_json(build)},
                          {"width_px", settings.width_px},
                          {"height_px", settings.height_px},
                          {"timing_profile", settings.timing.name},
                          {"memory_method", PeakMemory().method()}};
    std::ostringstream md;
    md << "# skyprobe bench\n\n"
       << describe(machine, build) << "\n\nFrames " << settings.width_px << "x" << settings.height_px
       << ", camera timing profile `" << settings.timing.name << "`.\n\n";

    if (dusk_mode) {
        DuskSettings dusk;
        if (o.has("--strategies")) {
            dusk.strategies = split_list(o.require("--strategies"));
            validate_strategies(dusk.strategies);
        }
        const std::vector<DuskRow> rows = run_dusk(dusk, setup, settings);
        md << "## Dusk sweep\n\n" << markdown_table(rows) << "\n";
        report["dusk"] = to_json(rows);
    } else if (day_mode) {
        DaySettings day;
        day.date = o.require("--day");
        day.interval_s = o.number("--interval", 60.0);
        day.scene.site = setup.site;
        day.scene.weather = weather_preset_from_name(o.get_or("--weather", "clear"));
        day.scene.seed = static_cast<std::uint64_t>(o.integer("--seed", 1));
        if (o.has("--strategies")) {
            day.strategies = split_list(o.require("--strategies"));
            validate_strategies(day.strategies);
        }
        const DaySummary summary = run_day(day, settings);
        md << "## Simulated day\n\n" << markdown_table(summary) << "\n";
        report["day"] = to_json(summary);
        if (!out_dir.empty()) write_text_file(out_dir / "day_probes.csv", csv(summary.probes));
    } else {
        std::vector<std::string> names = o.has("--scenes") ? split_list(o.require("--scenes"))
                                         : quick           ? quick_scene_names()
                                                           : all_scene_names();
        if (!o.has("--scenes") && !setup.env_map) std::erase(names, std::string("env_map"));
        std::vector<std::string> strategies = split_list(o.get_or("--strategies", "fixed,paper,predictive,bracket1"));
        validate_strategies(strategies);
        std::vector<BenchRow> rows;
        for (const auto& scene : make_scenes(names, setup)) {
            for (const auto& strategy : strategies) {
                rows.push_back(run_production_row(scene, strategy, settings));
                spdlog::info("event=bench_row scene={} strategy={} frames={} sky_rel_rms={:.5f}", scene.name, strategy,
                             rows.back().frames, rows.back().metrics.sky_rel_rms);
            }
            if (!o.flag("--no-hat")) {
                rows.push_back(run_hat_row(scene, settings));
                spdlog::info("event=bench_row scene={} strategy=bracket1 merge=hat frames={} sky_rel_rms={:.5f}",
                             scene.name, rows.back().frames, rows.back().metrics.sky_rel_rms);
            }
        }
        md << "## Scenes x strategies\n\n" << markdown_table(rows) << "\n";
        nlohmann::json json_rows = nlohmann::json::array();
        for (const auto& r : rows) json_rows.push_back(to_json(r));
        report["rows"] = json_rows;
        if (!out_dir.empty()) {
            const auto points = plot_points(rows);
            const bool text_ok =
                write_time_error_plot(points,
                                      {"skyprobe bench: run time against error (one point per scene and strategy)",
                                       "capture s + cpu s per probe (log)", "sky rel RMS (log)"},
                                      out_dir / "time_vs_error.png");
            report["plot_legend"] = series_colour_names(points);
            report["plot_text_rendered"] = text_ok;
            write_text_file(out_dir / "bench.csv", csv(rows));
        }
    }
    std::cout << md.str() << std::flush;
    if (!out_dir.empty()) {
        write_text_file(out_dir / "bench.md", md.str());
        write_text_file(out_dir / "bench.json", report.dump(2) + "\n");
    }
    return 0;
}

}  // namespace skyprobe::cli
