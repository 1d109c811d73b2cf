// `skyprobe capture`: one HDR probe through the pipeline the daemon uses (capture_probe), on the
// simulated camera or a real one through libgphoto2. Writes DIR/probe.exr, and for the simulator
// DIR/truth.exr (the true radiance at the capture's mid-point) and DIR/calibration.json (the true
// calibration); prints one JSON object. A real camera has no truth: its calibration comes from
// --calibration FILE. A failure removes whatever this run had already written, so DIR never holds
// half a result.
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/gphoto2_camera.hpp"
#include "skyprobe/capture/recovery.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "commands.hpp"
#include "log_to_stderr.hpp"
#include "gain_options.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/base/options.hpp"
#include "probe_json.hpp"
#include "scene_options.hpp"
#include "site_options.hpp"

namespace skyprobe::cli {
namespace {

constexpr const char* kUsage =
    "usage: skyprobe capture --camera sim [scene options] --strategy fixed|paper|predictive|bracket1\n"
    "         [--previous PROBE.exr] [--demosaic half|full] [--max-exposure S] [--max-iso N]\n"
    "         [--long-exposure-cap S] [--tolerance-pixels N]\n"
    "         --out DIR\n"
    "       skyprobe capture --camera gphoto2 --port ptpip:HOST:PORT:PORT|usb:BUS,DEV|auto [--model M]\n"
    "         --calibration FILE --lat DEG --lon DEG [--elevation M] --strategy ... [the options above]\n"
    "         --out DIR\n"
    "  writes DIR/probe.exr (with the simulator also DIR/truth.exr and DIR/calibration.json)\n"
    "  and prints one JSON object\n";

// Options only the simulator understands, and only a real camera.
const std::set<std::string> kGphoto2Only = {"--port", "--model", "--calibration"};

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

// The strategy's options, shared by both cameras.
PipelineOptions pipeline_options(const Options& o) {
    PipelineOptions options;
    options.strategy = o.require("--strategy");
    const std::string& strategy = options.strategy;
    if (!is_strategy_name(strategy)) {
        throw UsageError("--strategy '" + strategy + "' is not one of: " + strategy_name_list());
    }
    options.demosaic = demosaic_mode(o.get_or("--demosaic", "half"));
    options.limits.max_exposure_s = o.number("--max-exposure", options.limits.max_exposure_s);
    apply_gain_options(o, options.limits);
    const long long tolerance = o.integer("--tolerance-pixels", options.limits.thresholds.tolerance_pixels);
    if (tolerance < 0) throw UsageError("--tolerance-pixels must be >= 0");
    options.limits.thresholds.tolerance_pixels = static_cast<std::uint32_t>(tolerance);
    options.limits.validate();
    if (o.has("--previous")) options.previous = previous_summary(o.require("--previous"));
    return options;
}

// Writes DIR/probe.exr and prints the JSON object; `extra` writes the simulator's files (and
// registers them with `outputs`) and lists them in `files`.
template <typename Extra>
void write_and_print(PipelineResult& result, const std::filesystem::path& out, Extra&& extra) {
    std::filesystem::create_directories(out);
    OutputSet outputs;
    const auto probe_path = out / "probe.exr";
    {
        const auto t0 = std::chrono::steady_clock::now();
        write_probe_exr(result.probe, probe_path);
        result.cpu.write_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        outputs.wrote(probe_path);
    }
    nlohmann::json files = {{"probe", probe_path.string()}};
    extra(outputs, files);
    nlohmann::json j = probe_result_json(result);
    j["files"] = files;
    std::cout << j.dump() << "\n";
    outputs.commit();
}

int capture_simulated(const Options& o, const std::filesystem::path& out) {
    for (const auto& key : kGphoto2Only) {
        if (o.has(key)) throw UsageError(key + " is for --camera gphoto2 (the simulator knows its own optics)");
    }
    const SceneOptions scene = parse_scene_options(o);
    PipelineOptions options = pipeline_options(o);
    options.site = scene.scene.site;

    // The first exposure starts at --time: the clock begins one shutter lag earlier.
    ManualClock clock(scene.time - seconds_to_duration(scene.rig.timing.shutter_lag_s));
    SimulatedCamera camera(scene.scene, scene.rig, clock);
    const Calibration calibration = camera.true_calibration();
    PipelineResult result = capture_probe(camera, calibration, options, clock);
    write_and_print(result, out, [&](OutputSet& outputs, nlohmann::json& files) {
        const auto truth_path = out / "truth.exr", cal_path = out / "calibration.json";
        const auto& meta = result.probe.metadata;
        write_truth_exr(camera.render_truth(meta.capture_start + (meta.capture_end - meta.capture_start) / 2),
                        truth_path);
        outputs.wrote(truth_path);
        save_calibration(calibration, cal_path);
        outputs.wrote(cal_path);
        files["truth"] = truth_path.string();
        files["calibration"] = cal_path.string();
    });
    return 0;
}

std::string checked_port(const std::string& port) {
    if (port == "auto" || port.rfind("ptpip:", 0) == 0 || port.rfind("usb:", 0) == 0) return port;
    throw UsageError("--port '" + port + "' is not one of: ptpip:HOST[:PORT[:EVENTPORT]], usb:BUS,DEV, auto");
}

int capture_gphoto2(const Options& o, const std::filesystem::path& out) {
    for (const auto& key : scene_valued_options()) {
        if (o.has(key) && key != "--lat" && key != "--lon" && key != "--elevation") {
            throw UsageError(key + " is a simulated scene's option (allowed with --camera sim only)");
        }
    }
    for (const auto& key : scene_flag_options()) {
        if (o.has(key)) throw UsageError(key + " is a simulated scene's option (allowed with --camera sim only)");
    }
    Gphoto2Options camera_options;
    camera_options.port = checked_port(o.require("--port"));
    camera_options.model = o.get_or("--model", "");
    const std::optional<Site> site = site_options(o);
    if (!site) throw UsageError("--lat and --lon are required with --camera gphoto2 (the sun's position)");
    PipelineOptions options = pipeline_options(o);
    options.site = *site;
    Calibration calibration;
    try {
        calibration = load_calibration(o.require("--calibration"));
    } catch (const std::exception& e) {
        throw std::invalid_argument(e.what());  // load_calibration names the file
    }

    // One libgphoto2 context for the run (it must outlive the camera), the camera behind the
    // recovery ladder so a dropped frame is retried as in the daemon, and real time.
    const auto clock = make_system_clock();
    Gphoto2Context context;
    RecoveringCamera camera(make_gphoto2_connector(context, camera_options, *clock), *clock);
    const CameraHealth health = camera.health();
    if (!health.available) {
        throw std::runtime_error("no camera at " + camera_options.port + ": " + health.last_error);
    }
    PipelineResult result = capture_probe(camera, calibration, options, *clock);
    write_and_print(result, out, [](OutputSet&, nlohmann::json&) {});
    return 0;
}

}  // namespace

int cmd_capture(const Args& args) {
    // stdout carries exactly one JSON object: logs go to stderr.
    log_to_stderr("skyprobe-capture");
    auto valued = scene_valued_options();
    valued.insert({"--camera", "--strategy", "--previous", "--out", "--demosaic", "--max-exposure", "--max-iso",
                   "--long-exposure-cap", "--tolerance-pixels"});
    valued.insert(kGphoto2Only.begin(), kGphoto2Only.end());
    const auto parsed =
        parse_command_line(args, valued, scene_flag_options(), std::string(kUsage) + scene_options_usage());
    if (!parsed) return 0;
    const Options& o = *parsed;
    const std::string camera_name = o.require("--camera");
    const std::filesystem::path out = o.require("--out");
    if (camera_name == "sim") return capture_simulated(o, out);
    if (camera_name == "gphoto2") return capture_gphoto2(o, out);
    throw UsageError("--camera '" + camera_name + "' is not one of: sim, gphoto2");
}

}  // namespace skyprobe::cli
