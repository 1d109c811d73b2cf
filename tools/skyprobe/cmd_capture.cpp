// `skyprobe capture`: one HDR probe through the pipeline the daemon uses (capture_probe), on the
// simulated camera. Writes DIR/probe.exr, and for the simulator DIR/truth.exr (the true radiance at
// the capture's mid-point) and DIR/calibration.json (the true calibration); prints one JSON object.
// A failure removes whatever this run had already written, so DIR never holds half a result.
#include <chrono>
#include <filesystem>
#include <iostream>
#include <system_error>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/commands.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/options.hpp"
#include "skyprobe/probe_json.hpp"
#include "skyprobe/scene_options.hpp"

namespace skyprobe::cli {
namespace {

constexpr const char* kUsage =
    "usage: skyprobe capture --camera sim [scene options] --strategy fixed|paper|predictive|bracket1\n"
    "         [--previous PROBE.exr] [--demosaic half|full] [--max-exposure S] [--tolerance-pixels N]\n"
    "         --out DIR\n"
    "  writes DIR/probe.exr, DIR/truth.exr, DIR/calibration.json and prints one JSON object\n";

// Files written by this run, removed again unless the run completes.
class OutputSet {
public:
    void wrote(const std::filesystem::path& p) { written_.push_back(p); }
    void commit() { written_.clear(); }
    ~OutputSet() {
        for (const auto& p : written_) {
            std::error_code ec;
            std::filesystem::remove(p, ec);
        }
    }

private:
    std::vector<std::filesystem::path> written_;
};

SkyRadianceSummary previous_summary(const std::filesystem::path& path) {
    ProbeMetadata m;
    try {
        m = read_probe_metadata(path);
    } catch (const ProbeFileError& e) {
        throw std::invalid_argument(std::string("--previous: ") + e.what());
    }
    if (!m.planning || !m.planning->valid()) {
        throw std::invalid_argument("--previous: " + path.string() +
                                    " carries no planning summary (header attribute skyprobe:planning)");
    }
    return *m.planning;
}

DemosaicMode demosaic_mode(const std::string& text) {
    if (text == "half") return DemosaicMode::half_size;
    if (text == "full") return DemosaicMode::full_size;
    throw UsageError("--demosaic '" + text + "' is not one of: half, full");
}

}  // namespace

int cmd_capture(const Args& args) {
    // stdout carries exactly one JSON object: logs go to stderr.
    spdlog::set_default_logger(spdlog::stderr_color_mt("skyprobe-capture"));
    auto valued = scene_valued_options();
    valued.insert({"--camera", "--strategy", "--previous", "--out", "--demosaic", "--max-exposure",
                   "--tolerance-pixels"});
    auto flags = scene_flag_options();
    flags.insert("--help");
    const Options o(args, valued, flags);
    if (o.flag("--help")) {
        std::cout << kUsage << scene_options_usage();
        return 0;
    }
    if (!o.positional().empty()) throw UsageError("unexpected argument '" + o.positional().front() + "'");
    const std::string camera_name = o.require("--camera");
    if (camera_name != "sim") {
        throw UsageError("--camera '" + camera_name + "' is not supported here (allowed: sim; the daemon drives gphoto2)");
    }
    const std::string strategy = o.require("--strategy");
    if (strategy != "fixed" && strategy != "paper" && strategy != "predictive" && strategy != "bracket1") {
        throw UsageError("--strategy '" + strategy + "' is not one of: fixed, paper, predictive, bracket1");
    }
    const std::filesystem::path out = o.require("--out");
    const SceneOptions scene = parse_scene_options(o);

    PipelineOptions options;
    options.strategy = strategy;
    options.site = scene.scene.site;
    options.demosaic = demosaic_mode(o.get_or("--demosaic", "half"));
    options.limits.max_exposure_s = o.number("--max-exposure", options.limits.max_exposure_s);
    const long long tolerance = o.integer("--tolerance-pixels", options.limits.thresholds.tolerance_pixels);
    if (tolerance < 0) throw UsageError("--tolerance-pixels must be >= 0");
    options.limits.thresholds.tolerance_pixels = static_cast<std::uint32_t>(tolerance);
    options.limits.validate();
    if (o.has("--previous")) options.previous = previous_summary(o.require("--previous"));

    // The first exposure starts at --time: the clock begins one shutter lag earlier.
    ManualClock clock(scene.time - seconds_to_duration(scene.rig.timing.shutter_lag_s));
    SimulatedCamera camera(scene.scene, scene.rig, clock);
    const Calibration calibration = camera.true_calibration();
    PipelineResult result = capture_probe(camera, calibration, options, clock);

    std::filesystem::create_directories(out);
    OutputSet outputs;
    const auto probe_path = out / "probe.exr", truth_path = out / "truth.exr", cal_path = out / "calibration.json";
    {
        const auto t0 = std::chrono::steady_clock::now();
        write_probe_exr(result.probe, probe_path);
        result.cpu.write_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        outputs.wrote(probe_path);
    }
    const auto& meta = result.probe.metadata;
    write_truth_exr(camera.render_truth(meta.capture_start + (meta.capture_end - meta.capture_start) / 2), truth_path);
    outputs.wrote(truth_path);
    save_calibration(calibration, cal_path);
    outputs.wrote(cal_path);

    nlohmann::json j = probe_result_json(result);
    j["files"] = {{"probe", probe_path.string()}, {"truth", truth_path.string()}, {"calibration", cal_path.string()}};
    std::cout << j.dump() << "\n";
    outputs.commit();
    return 0;
}

}  // namespace skyprobe::cli
