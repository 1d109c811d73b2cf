// `skyprobe simulate`: renders one raw frame of the simulated sky camera and writes
// DIR/frame.dng, DIR/truth.exr (the true radiance, cd/m²), DIR/cloud_mask.exr (the true cloud mask)
// and DIR/calibration.json (the true calibration), then prints one JSON object describing the frame on stdout.
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <set>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/raw_io.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "commands.hpp"
#include "skyprobe/base/options.hpp"
#include "scene_options.hpp"

namespace skyprobe::cli {
namespace {

constexpr const char* kUsage =
    "usage: skyprobe simulate SCENE --aperture F --shutter 1/8000 [--iso 100] --out DIR\n"
    "  writes DIR/frame.dng, DIR/truth.exr, DIR/cloud_mask.exr, DIR/calibration.json and prints a JSON summary\n";

// Max raw value above black within the sun's disc (plus a pixel), when the sun is in view.
std::optional<int> max_raw_in_sun_disc(const RawFrame& f, const Calibration& cal, const std::array<double, 2>& p) {
    const double radius_px = 0.265 / 90.0 * cal.fisheye.radius_px * 1.6 + 1.5;
    std::optional<int> best;
    for (int y = static_cast<int>(std::floor(p[1] - radius_px)); y <= static_cast<int>(std::ceil(p[1] + radius_px));
         ++y) {
        for (int x = static_cast<int>(std::floor(p[0] - radius_px)); x <= static_cast<int>(std::ceil(p[0] + radius_px));
             ++x) {
            if (x < 0 || y < 0 || x >= f.width_px || y >= f.height_px) continue;
            if (std::hypot(x + 0.5 - p[0], y + 0.5 - p[1]) > radius_px) continue;
            const int v = static_cast<int>(f.at(x, y)) - f.black_level_dn;
            best = std::max(best.value_or(std::numeric_limits<int>::min()), v);
        }
    }
    return best;
}

}  // namespace

int cmd_simulate(const Args& args) {
    std::set<std::string> valued = scene_valued_options();
    valued.insert({"--aperture", "--shutter", "--iso", "--out"});
    const auto parsed_options =
        parse_command_line(args, valued, scene_flag_options(), std::string(kUsage) + scene_options_usage());
    if (!parsed_options) return 0;
    const Options& o = *parsed_options;

    const SceneOptions parsed = parse_scene_options(o);
    const SceneConfig& scene = parsed.scene;
    const SimRigConfig& rig = parsed.rig;
    const UtcTime time = parsed.time;
    const double f_number = o.require_number("--aperture");
    const double shutter_s = parse_shutter(o.require("--shutter"));
    const long long iso = o.integer("--iso", 100);
    const std::filesystem::path out = o.require("--out");

    // Start the clock one shutter lag early so the exposure begins exactly at --time.
    ManualClock clock(time - seconds_to_duration(rig.timing.shutter_lag_s));
    SimulatedCamera camera(scene, rig, clock);
    RawFrame frame;
    try {
        frame = camera.capture({f_number, shutter_s, static_cast<int>(iso)});
    } catch (const CameraError& e) {
        if (e.kind() == CameraError::Kind::unsupported) throw UsageError(e.what());
        throw;
    }
    const Calibration calibration = camera.true_calibration();
    const UtcTime scene_time = SimulatedCamera::scene_time(frame);
    const TruthImage truth = camera.render_truth(scene_time);

    std::filesystem::create_directories(out);
    write_dng(frame, out / "frame.dng");
    write_truth_exr(truth, out / "truth.exr");
    write_cloud_mask_exr(camera.render_truth_cloud_mask(scene_time), out / "cloud_mask.exr");
    save_calibration(calibration, out / "calibration.json");

    const SunPosition sun = sun_position(scene.site, scene_time);
    nlohmann::json sun_json{{"azimuth_deg", sun.azimuth_deg},
                            {"elevation_deg", sun.elevation_deg},
                            {"apparent_elevation_deg", sun.apparent_elevation_deg}};
    nlohmann::json max_sun = nullptr;
    const SkyDirection seen{sun.azimuth_deg, sun.apparent_elevation_deg};
    const auto pixel = calibration.pixel_of_direction(seen);
    const bool in_view = pixel && calibration.is_sky(seen);
    sun_json["in_view"] = in_view;
    if (in_view) {
        sun_json["pixel"] = {{"x", (*pixel)[0]}, {"y", (*pixel)[1]}};
        if (auto m = max_raw_in_sun_disc(frame, calibration, *pixel)) max_sun = *m;
    }
    const SkyMask mask(calibration, frame.width_px, frame.height_px);
    const ExposureThresholds thresholds = ExposureThresholds{}.scaled_to(frame.white_level_dn);
    const FrameAnalysis analysis = analyze_frame(frame, mask, thresholds);

    nlohmann::json j{
        {"settings",
         {{"f_number", frame.settings.f_number},
          {"shutter_s", frame.settings.shutter_s},
          {"shutter", format_shutter(frame.settings.shutter_s)},
          {"iso", frame.settings.iso}}},
        {"exposure_start", format_iso8601_utc(frame.exposure_start)},
        {"exposure_end", format_iso8601_utc(frame.exposure_end)},
        {"site",
         {{"latitude_deg", scene.site.latitude_deg},
          {"longitude_deg", scene.site.longitude_deg},
          {"elevation_m", scene.site.elevation_m}}},
        {"scene", scene.env_map ? "env-map" : to_string(scene.weather)},
        {"seed", scene.seed},
        {"turbidity", camera.scene().turbidity()},
        {"width_px", frame.width_px},
        {"height_px", frame.height_px},
        {"black_level_dn", frame.black_level_dn},
        {"white_level_dn", frame.white_level_dn},
        {"sun", sun_json},
        {"max_raw_in_sun_disc", max_sun},
        {"sky_pixels", analysis.sky_pixels},
        {"saturated_sky_fraction", analysis.saturated_sky_fraction},
        {"underexposed_sky_fraction", analysis.underexposed_sky_fraction},
        {"thresholds_dn", {{"underexposed", thresholds.underexposed_dn}, {"saturated", thresholds.saturated_dn}}},
        {"files",
         {{"frame", (out / "frame.dng").string()},
          {"truth", (out / "truth.exr").string()},
          {"cloud_mask", (out / "cloud_mask.exr").string()},
          {"calibration", (out / "calibration.json").string()}}},
    };
    if (scene.env_map) {
        j["env_map"] = {{"path", scene.env_map->path.string()},
                        {"rotate_deg", scene.env_map->rotate_deg},
                        {"scale", scene.env_map->scale}};
    }
    std::cout << j.dump() << "\n";
    return 0;
}

}  // namespace skyprobe::cli
