#include "skyprobe/bench/run.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "skyprobe/base/exr_rgb.hpp"
#include "skyprobe/bench/coverage.hpp"
#include "skyprobe/bench/machine.hpp"
#include "skyprobe/bench/products_score.hpp"
#include "skyprobe/bench/score.hpp"
#include "skyprobe/capture/raw_io.hpp"
#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/products/compute.hpp"

namespace skyprobe::bench {
namespace {

constexpr int kMaxDrivenFrames = 64;  // a strategy that never finishes is a bug, not a long probe

// Elapsed real time of a computation (benchmark measurement, not the time of day).
class Stopwatch {
public:
    double ms() const {
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
    }

private:
    std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

LinearImage as_linear_image(TruthImage&& truth, const Calibration& calibration) {
    LinearImage img;
    img.width_px = truth.width_px;
    img.height_px = truth.height_px;
    img.rgb = std::move(truth.rgb);
    img.fisheye = calibration.fisheye;
    return img;
}

std::filesystem::path probe_path(const RunSettings& settings, const std::string& scene, const std::string& tag) {
    return settings.scratch_dir / (scene + "_" + tag + ".exr");
}

// Writes the probe (timed: the write stage) and returns the elapsed milliseconds.
double write_timed(const Probe& probe, const std::filesystem::path& path, bool keep) {
    const Stopwatch w;
    write_probe_exr(probe, path);
    const double ms = w.ms();
    if (!keep) std::filesystem::remove(path);
    return ms;
}

// What the scoring found that the strategy's own flags may not say: an integral that is only a lower
// bound because it includes pixels saturated in every frame.
void add_score_flags(BenchRow& row) {
    if (row.metrics.ghi_lower_bound) row.flags.emplace_back("ghi_lower_bound");
    if (row.metrics.sun_energy_lower_bound) row.flags.emplace_back("sun_energy_lower_bound");
    if (row.products.lower_bound) row.flags.emplace_back("products_lower_bound");
}

// The full-size truth for the peers, composed like score_against_truth's on the half-size grid
// score_file scores them on: a sensor pixel takes the sun-time truth when the grid pixel it falls in
// (luminance_on_grid's mapping) is in the merge's sun region (kProbeSunRegionDeg around `region`, the
// sun at the capture's start), so both see the same composition.
TruthImage composed_sensor_truth(const SimulatedCamera& camera, const Calibration& cal, UtcTime sky_time,
                                 UtcTime sun_time, const SkyDirection& region) {
    TruthImage truth = camera.render_truth(sky_time);
    if (sun_time == sky_time) return truth;
    const TruthImage at_sun = camera.render_truth(sun_time);
    const int w = cal.width_px / 2, h = cal.height_px / 2;
    const FisheyeGeometry grid = scaled_geometry(cal, w);
    const std::vector<std::uint8_t> cone =
        sun_cone_mask(calibration_for_geometry(cal, grid, w, h), region, kProbeSunRegionDeg);
    const double scale = grid.radius_px / cal.fisheye.radius_px;
    for (int y = 0; y < truth.height_px; ++y) {
        const auto iy = static_cast<long>(std::floor(grid.center_y_px + (y + 0.5 - cal.fisheye.center_y_px) * scale));
        if (iy < 0 || iy >= h) continue;
        for (int x = 0; x < truth.width_px; ++x) {
            const auto ix =
                static_cast<long>(std::floor(grid.center_x_px + (x + 0.5 - cal.fisheye.center_x_px) * scale));
            if (ix < 0 || ix >= w ||
                !cone[static_cast<std::size_t>(iy) * static_cast<std::size_t>(w) + static_cast<std::size_t>(ix)]) {
                continue;
            }
            const std::size_t s = 3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(truth.width_px) +
                                       static_cast<std::size_t>(x));
            for (int c = 0; c < 3; ++c)
                truth.rgb[s + static_cast<std::size_t>(c)] = at_sun.rgb[s + static_cast<std::size_t>(c)];
        }
    }
    return truth;
}

}  // namespace

namespace {

// The probe's products (timed: the products stage; the geometry tables, which the daemon builds once
// per calibration, beforehand) against the same products of the scene's truth at full sensor size,
// composed at the probe's two reference times as the luminance score composes it.
void add_products_score(BenchRow& row, const Probe& probe, const SimulatedCamera& camera) {
    const ProbeMetadata& m = probe.metadata;
    const Calibration cal = camera.true_calibration();
    const ProbeGeometry geometry = ProbeGeometry::of(probe, cal);
    const Stopwatch w;
    const SkyProducts products = compute_products(probe, geometry);
    row.cpu_ms.products = w.ms();
    const SkyDirection region = camera.scene().at(m.capture_start).sun().direction();
    const TruthImage truth = composed_sensor_truth(camera, cal, m.sky_reference_time, m.sun_reference_time, region);
    const TruthCloudMask mask = camera.render_truth_cloud_mask(m.sky_reference_time);
    const Probe truth_probe = truth_as_probe(truth, mask, cal, m);
    const ProbeGeometry truth_geometry = ProbeGeometry::of(truth_probe, cal);
    row.products = score_products(products, compute_products(truth_probe, truth_geometry),
                                  camera.scene().at(m.sun_reference_time).sun().direction(),
                                  truth_cloud_fraction(mask, truth_geometry));
}

}  // namespace

SimRigConfig rig_for(const RunSettings& settings) {
    SimRigConfig rig = SimRigConfig::with_size(settings.width_px, settings.height_px);
    rig.timing = settings.timing;
    return rig;
}

namespace {

DemosaicMode develop_mode_of(const Probe& probe, const Calibration& sensor_calibration) {
    if (probe.width_px == sensor_calibration.width_px && probe.height_px == sensor_calibration.height_px)
        return DemosaicMode::full_size;
    if (probe.width_px == sensor_calibration.width_px / 2 && probe.height_px == sensor_calibration.height_px / 2)
        return DemosaicMode::half_size;
    throw std::invalid_argument("probe " + std::to_string(probe.width_px) + "x" + std::to_string(probe.height_px) +
                                " is neither the full nor the half size of the camera's " +
                                std::to_string(sensor_calibration.width_px) + "x" +
                                std::to_string(sensor_calibration.height_px));
}

}  // namespace

SkyMetrics score_against_truth(const Probe& probe, const SimulatedCamera& camera) {
    const ProbeMetadata& m = probe.metadata;
    if (m.frames.empty()) throw std::invalid_argument("probe has no frames: no reference time");
    const Calibration cal = camera.true_calibration();
    const DemosaicMode mode = develop_mode_of(probe, cal);
    // The scene's truth and its CFA-sampled, developed copy, both on the probe's grid, at one moment.
    struct Truths {
        std::vector<double> scene, sampled;
    };
    auto truth_at = [&](UtcTime t) {
        TruthImage render = camera.render_truth(t);
        Truths out;
        out.sampled = probe_luminance(developed_truth(render.rgb, cal, camera.rig().sensor.cfa, mode, m));
        const LinearImage image = as_linear_image(std::move(render), cal);
        out.scene = luminance_on_grid(image, cal.luminance_weights, probe.fisheye, probe.width_px, probe.height_px);
        return out;
    };
    const Calibration grid = calibration_for_geometry(cal, probe.fisheye, probe.width_px, probe.height_px);
    const SkyDirection sun = camera.scene().at(m.sun_reference_time).sun().direction();
    Truths truth = truth_at(m.sky_reference_time);
    if (m.sun_reference_time != m.sky_reference_time) {
        // The merge's sun region is centred on the sun at the capture's start (pipeline.hpp).
        const SkyDirection region = camera.scene().at(m.capture_start).sun().direction();
        const Truths at_sun = truth_at(m.sun_reference_time);
        truth.scene = compose_truth(truth.scene, at_sun.scene, grid, region, kProbeSunRegionDeg);
        truth.sampled = compose_truth(truth.sampled, at_sun.sampled, grid, region, kProbeSunRegionDeg);
    }
    return score_luminance(probe_luminance(probe), &probe.validity, truth.scene, truth.sampled, grid, sun);
}

BenchRow run_production_row(const BenchScene& scene, const std::string& strategy, const RunSettings& settings) {
    const bool predictive = strategy == "predictive";
    ManualClock clock(scene.time - (predictive ? seconds_to_duration(settings.previous_probe_lead_s) : Duration{}));
    SimulatedCamera camera(scene.config, rig_for(settings), clock);
    const Calibration cal = camera.true_calibration();
    PipelineOptions options;
    options.strategy = strategy;
    options.limits = settings.limits;
    options.site = scene.config.site;
    if (predictive) {
        PipelineOptions first = options;
        first.strategy = "paper";
        options.previous = capture_probe(camera, cal, first, clock).summary;
        clock.sleep_until(scene.time);
    }
    BenchRow row;
    row.scene = scene.name;
    row.strategy = strategy;
    row.merge = "inverse_variance";
    const PeakMemory memory;
    PipelineResult result = capture_probe(camera, cal, options, clock);
    result.cpu.write_ms = write_timed(result.probe, probe_path(settings, scene.name, strategy), settings.keep_probes);
    row.peak_memory_mib = memory.peak_mib();
    row.frames = static_cast<int>(result.probe.metadata.frames.size());
    row.bound_frames = coverage_bound_at(camera, scene.time, settings.limits).frames;
    row.capture_s = result.capture_s;
    row.cpu_ms = {result.cpu.analysis_ms, result.cpu.merge_ms, result.cpu.demosaic_ms, result.cpu.write_ms};
    row.flags = result.probe.metadata.flags;
    row.metrics = score_against_truth(result.probe, camera);
    add_products_score(row, result.probe, camera);
    add_score_flags(row);
    return row;
}

DrivenCapture drive_strategy(SimulatedCamera& camera, const Calibration& calibration, const Site& site,
                             ExposureStrategy& strategy, const StrategyLimits& limits,
                             const std::function<void(const RawFrame&, const FrameAnalysis&)>& on_frame) {
    const CameraCapabilities caps = camera.capabilities();
    const SkyMask mask(calibration, caps.width_px, caps.height_px);
    DrivenCapture out;
    while (auto plan = strategy.next()) {
        if (static_cast<int>(out.frames.size()) >= kMaxDrivenFrames) {
            throw std::runtime_error("strategy " + strategy.name() + " asked for more than " +
                                     std::to_string(kMaxDrivenFrames) + " frames");
        }
        const RawFrame frame = camera.capture(plan->request);
        const Stopwatch w;
        // As the pipeline analyses: the frames are the ones capture_probe would take.
        const FrameAnalysis analysis = analyze_frame_at_site(frame, mask, limits.thresholds, calibration, site);
        strategy.observe(frame, analysis);
        out.analysis_ms += w.ms();
        out.frames.push_back({frame.settings, frame.exposure_start, frame.exposure_end, analysis.saturated_sky_fraction,
                              analysis.underexposed_sky_fraction, plan->reason});
        on_frame(frame, analysis);
    }
    out.flags = strategy.flags();
    // Camera-bound, defined as the pipeline does (PipelineResult::capture_s): from the first
    // frame's exposure start to the last frame's exposure end, on the camera's clock.
    if (!out.frames.empty()) {
        out.capture_s = duration_to_seconds(out.frames.back().exposure_end - out.frames.front().exposure_start);
    }
    return out;
}

int dump_frames(const BenchScene& scene, const std::string& strategy_name, const RunSettings& settings,
                const std::filesystem::path& dir) {
    std::filesystem::create_directories(dir / "frames");
    ManualClock clock(scene.time);
    SimulatedCamera camera(scene.config, rig_for(settings), clock);
    const Calibration cal = camera.true_calibration();
    auto strategy = make_strategy(strategy_name, camera.capabilities(), settings.limits, std::nullopt, clock.now());
    nlohmann::json frames = nlohmann::json::array();
    const DrivenCapture capture = drive_strategy(camera, cal, scene.config.site, *strategy, settings.limits,
                                                 [&](const RawFrame& frame, const FrameAnalysis&) {
                                                     char name[32];
                                                     std::snprintf(name, sizeof name, "frame_%02zu.dng", frames.size());
                                                     write_dng(frame, dir / "frames" / name);
                                                     frames.push_back({{"file", std::string("frames/") + name},
                                                                       {"f_number", frame.settings.f_number},
                                                                       {"shutter_s", frame.settings.shutter_s},
                                                                       {"iso", frame.settings.iso}});
                                                 });
    if (capture.frames.empty()) throw std::runtime_error("strategy " + strategy_name + " took no frames");
    const auto& first = capture.frames.front();
    // The peers' truth at the frames' own moments, which no tool's merge moved: the first frame's
    // for the sky (the frame a motion disagreement keeps), the shortest frame's for the sun.
    const UtcTime sky_time = frame_middle(first);
    const UtcTime sun_time = shortest_frame_middle(capture.frames);
    const SunPosition sun = camera.scene().at(sun_time).sun();
    const TruthImage truth = composed_sensor_truth(camera, cal, sky_time, sun_time,
                                                   camera.scene().at(first.exposure_start).sun().direction());
    write_truth_exr(truth, dir / "truth.exr");
    const Probe sampled = developed_truth(truth.rgb, cal, camera.rig().sensor.cfa, DemosaicMode::half_size);
    write_exr_rgb(dir / "truth_sampled.exr", sampled.width_px, sampled.height_px, sampled.rgb_cd_m2);
    save_calibration(cal, dir / "calibration.json");
    const nlohmann::json scene_json{
        {"scene", scene.name},
        {"strategy", strategy_name},
        {"reference_time", format_iso8601_utc(sky_time)},
        {"sky_reference_time", format_iso8601_utc(sky_time)},
        {"sun_reference_time", format_iso8601_utc(sun_time)},
        {"truth",
         "within truth_sun_cone_deg of the sun (half-size grid) at "
         "sun_reference_time, the rest at sky_reference_time"},
        {"truth_sun_cone_deg", kProbeSunRegionDeg},
        {"truth_sampled",
         "truth.exr sampled on the sensor's CFA and developed half size like a probe "
         "(what a perfect merge gives): the sun's energy is scored against it"},
        // The site, so that `skyprobe merge --lat --lon` can place the sun as the bench does.
        {"site",
         {{"latitude_deg", scene.config.site.latitude_deg},
          {"longitude_deg", scene.config.site.longitude_deg},
          {"elevation_m", scene.config.site.elevation_m}}},
        {"sun_azimuth_deg", sun.azimuth_deg},
        {"sun_elevation_deg", sun.elevation_deg},
        {"width_px", settings.width_px},
        {"height_px", settings.height_px},
        {"capture_s", capture.capture_s},
        {"flags", capture.flags},
        {"frames", frames}};
    write_text_file(dir / "scene.json", scene_json.dump(2) + "\n");
    return static_cast<int>(capture.frames.size());
}

BenchRow run_hat_row(const BenchScene& scene, const RunSettings& settings) {
    ManualClock clock(scene.time);
    SimulatedCamera camera(scene.config, rig_for(settings), clock);
    const Calibration cal = camera.true_calibration();
    BenchRow row;
    row.scene = scene.name;
    row.strategy = "bracket1";
    row.merge = "hat";
    Probe probe;
    {
        const PeakMemory memory;
        auto strategy = make_strategy("bracket1", camera.capabilities(), settings.limits, std::nullopt, clock.now());
        MergeOptions merge_options;
        merge_options.thresholds = settings.limits.thresholds;
        merge_options.weighting = MergeWeighting::hat;
        StreamingMerger merger(cal, settings.width_px, settings.height_px, merge_options);
        const DrivenCapture capture = drive_strategy(camera, cal, scene.config.site, *strategy, settings.limits,
                                                     [&](const RawFrame& frame, const FrameAnalysis&) {
                                                         const Stopwatch w;
                                                         merger.add(frame);
                                                         row.cpu_ms.merge += w.ms();
                                                     });
        if (capture.frames.empty()) throw std::runtime_error("bracket1 took no frames on scene " + scene.name);
        const Stopwatch finish;
        const MergedMosaic mosaic = merger.finish();
        row.cpu_ms.merge += finish.ms();
        ProbeMetadata metadata;
        metadata.capture_start = capture.frames.front().exposure_start;
        metadata.capture_end = capture.frames.back().exposure_end;
        metadata.site = scene.config.site;
        metadata.strategy = "bracket1";
        metadata.calibration_id = cal.id;
        metadata.camera = camera.identity();
        metadata.frames = capture.frames;
        metadata.flags = capture.flags;
        // No motion test and no sun region in the hat merge: the disc still comes from the shortest
        // frame only, and the sky is timed by the frames that measured it, as in the other rows.
        set_reference_times(metadata, mosaic,
                            sun_position(scene.config.site, metadata.capture_start).elevation_deg > 0.0);
        metadata.sun = sun_position(scene.config.site, metadata.sun_reference_time);
        const Stopwatch develop_time;
        probe = develop(mosaic, cal, DemosaicMode::half_size, metadata);
        row.cpu_ms.demosaic = develop_time.ms();
        row.cpu_ms.analysis = capture.analysis_ms;
        row.cpu_ms.write = write_timed(probe, probe_path(settings, scene.name, "bracket1_hat"), settings.keep_probes);
        row.peak_memory_mib = memory.peak_mib();
        row.frames = static_cast<int>(capture.frames.size());
        row.capture_s = capture.capture_s;
        row.flags = capture.flags;
    }
    row.metrics = score_against_truth(probe, camera);
    add_products_score(row, probe, camera);
    add_score_flags(row);
    return row;
}

}  // namespace skyprobe::bench
