#include "scene_options.hpp"

#include <sstream>

namespace skyprobe::cli {

namespace {

double require_in_range(const Options& o, const std::string& key, double lo, double hi) {
    const double v = o.require_number(key);
    if (!(v >= lo && v <= hi)) {
        std::ostringstream s;
        s << key << " " << v << " is out of range [" << lo << ", " << hi << "]";
        throw UsageError(s.str());
    }
    return v;
}

double positive(const Options& o, const std::string& key, double fallback) {
    const double v = o.number(key, fallback);
    if (!(v > 0.0)) throw UsageError(key + " must be positive");
    return v;
}

}  // namespace

std::set<std::string> scene_valued_options() {
    return {"--lat",       "--lon",        "--elevation", "--time",      "--scene",         "--seed",
            "--env-map",   "--env-rotate", "--env-scale", "--width",     "--height",        "--turbidity",
            "--wind-east", "--wind-north", "--timing",    "--sun-luminance"};
}

std::set<std::string> scene_flag_options() { return {"--noise-free"}; }

const char* scene_options_usage() {
    return "  scene: --lat DEG --lon DEG [--elevation M] --time ISO8601\n"
           "         [--scene clear|hazy|scattered|broken|overcast] [--seed N]\n"
           "         [--env-map FILE.exr --env-rotate DEG --env-scale X] [--width W --height H]\n"
           "         [--turbidity T] [--wind-east M/S --wind-north M/S] [--sun-luminance CD_M2]\n"
           "         [--timing paper|modern] [--noise-free]\n";
}

SceneOptions parse_scene_options(const Options& o) {
    SceneOptions s;
    SceneConfig& scene = s.scene;
    scene.site.latitude_deg = require_in_range(o, "--lat", -90.0, 90.0);
    scene.site.longitude_deg = require_in_range(o, "--lon", -180.0, 180.0);
    scene.site.elevation_m = o.number("--elevation", 0.0);
    if (!(scene.site.elevation_m >= -500.0 && scene.site.elevation_m <= 9000.0)) {
        throw UsageError("--elevation must be within [-500, 9000] m");
    }
    s.time = parse_iso8601(o.require("--time"));  // a time without a zone is an error
    scene.weather = weather_preset_from_name(o.get_or("--scene", "clear"));
    const long long seed = o.integer("--seed", 1);
    if (seed < 0) throw UsageError("--seed must be a non-negative integer");
    scene.seed = static_cast<std::uint64_t>(seed);
    if (o.has("--env-map")) {
        scene.env_map =
            EnvironmentMapSource{o.require("--env-map"), o.number("--env-rotate", 0.0), o.number("--env-scale", 1.0)};
    } else if (o.has("--env-rotate") || o.has("--env-scale")) {
        throw UsageError("--env-rotate and --env-scale need --env-map");
    }
    if (o.has("--turbidity")) scene.turbidity = require_in_range(o, "--turbidity", 1.5, 12.0);
    scene.wind_east_m_s = o.number("--wind-east", scene.wind_east_m_s);
    scene.wind_north_m_s = o.number("--wind-north", scene.wind_north_m_s);
    if (o.has("--sun-luminance")) scene.sun_luminance_cd_m2 = positive(o, "--sun-luminance", 1.0);

    const long long width = o.integer("--width", 5616);
    const long long height = o.integer("--height", 3744);
    if (width < 16 || height < 16 || width > 20000 || height > 20000 || width % 2 || height % 2) {
        throw UsageError("--width and --height must be even and within 16..20000 px");
    }
    s.rig = SimRigConfig::with_size(static_cast<int>(width), static_cast<int>(height));
    const std::string timing = o.get_or("--timing", "paper");
    if (timing == "paper") {
        s.rig.timing = TimingProfile::paper();
    } else if (timing == "modern") {
        s.rig.timing = TimingProfile::modern();
    } else {
        throw UsageError("--timing '" + timing + "' is not one of: paper, modern");
    }
    if (o.flag("--noise-free")) s.rig.sensor.noise = false;
    return s;
}

}  // namespace skyprobe::cli
