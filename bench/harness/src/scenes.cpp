#include "skyprobe/bench/scenes.hpp"

#include <algorithm>
#include <chrono>
#include <stdexcept>

namespace skyprobe::bench {
namespace {

constexpr double kHighSunSearchStepS = 60.0;

// The time of the day's highest sun (minute resolution).
UtcTime solar_noon(const Site& site, UtcTime midnight) {
    UtcTime best = midnight;
    double best_el = -90.0;
    for (double s = 0.0; s < 86400.0; s += kHighSunSearchStepS) {
        const UtcTime t = midnight + seconds_to_duration(s);
        const double el = sun_position(site, t).elevation_deg;
        if (el > best_el) {
            best_el = el;
            best = t;
        }
    }
    return best;
}

// Clouds move: try seeds until the sun is in the clear (want_sun) or well hidden at `t`.
std::uint64_t seed_for_sun(SceneConfig config, UtcTime t, bool want_sun) {
    for (std::uint64_t seed = 1; seed <= 200; ++seed) {
        config.seed = seed;
        const double transmission = SkyScene(config).at(t).sun_transmission();
        if (want_sun ? transmission > 0.95 : transmission < 0.05) return seed;
    }
    throw std::runtime_error(std::string("bench: no seed in 1..200 puts the sun ") +
                             (want_sun ? "in the clear" : "behind a cloud") + " for preset " +
                             to_string(config.weather));
}

SceneConfig base(const SceneSetup& setup, WeatherPreset weather) {
    SceneConfig c;
    c.site = setup.site;
    c.weather = weather;
    return c;
}

}  // namespace

UtcTime parse_date(const std::string& date) {
    return parse_iso8601(date + "T00:00:00Z");
}

UtcTime sun_crossing_on(const Site& site, const std::string& date, double elevation_deg, bool rising) {
    const UtcTime midnight = parse_date(date);
    const auto t = next_sun_crossing(site, midnight, elevation_deg, rising, std::chrono::hours(24));
    if (!t) {
        throw std::invalid_argument("bench: on " + date + " the sun does not cross " + std::to_string(elevation_deg) +
                                    " degrees " + (rising ? "rising" : "setting") + " at this site");
    }
    return *t;
}

const std::vector<std::string>& all_scene_names() {
    static const std::vector<std::string> names{"clear_high_sun", "clear_low_sun", "hazy",      "scattered_sun_out",
                                                "sun_behind_cloud", "overcast",    "twilight",  "fast_clouds",
                                                "sun_too_bright",  "env_map"};
    return names;
}

const std::vector<std::string>& quick_scene_names() {
    static const std::vector<std::string> names{"clear_high_sun", "sun_behind_cloud", "overcast", "twilight"};
    return names;
}

std::vector<BenchScene> make_scenes(const std::vector<std::string>& names, const SceneSetup& setup) {
    const UtcTime midnight = parse_date(setup.date);
    const UtcTime noon = solar_noon(setup.site, midnight);
    // Mid-morning: the sun 45 degrees up, so clouds and haze are seen against a bright sky.
    const UtcTime morning = sun_crossing_on(setup.site, setup.date, 45.0, true);
    std::vector<BenchScene> scenes;
    for (const auto& name : names) {
        BenchScene s;
        s.name = name;
        if (name == "clear_high_sun") {
            s.config = base(setup, WeatherPreset::clear);
            s.time = noon;
        } else if (name == "clear_low_sun") {
            s.config = base(setup, WeatherPreset::clear);
            s.time = sun_crossing_on(setup.site, setup.date, 8.0, true);
        } else if (name == "hazy") {
            s.config = base(setup, WeatherPreset::hazy);
            s.time = morning;
        } else if (name == "scattered_sun_out" || name == "sun_behind_cloud") {
            const bool out = name == "scattered_sun_out";
            s.config = base(setup, out ? WeatherPreset::scattered : WeatherPreset::broken);
            s.time = morning;
            s.config.seed = seed_for_sun(s.config, s.time, out);
        } else if (name == "overcast") {
            s.config = base(setup, WeatherPreset::overcast);
            s.time = noon;
        } else if (name == "twilight") {
            // Pre-dawn: the sun 4 degrees below the horizon, inside civil twilight.
            s.config = base(setup, WeatherPreset::clear);
            s.time = sun_crossing_on(setup.site, setup.date, -4.0, true);
        } else if (name == "fast_clouds") {
            s.config = base(setup, WeatherPreset::scattered);
            s.config.wind_east_m_s = 35.0;  // ~1.3 deg/s at the zenith for a 1500 m cloud base
            s.config.wind_north_m_s = 15.0;
            s.time = morning;
            s.note = "wind 35 m/s E, 15 m/s N";
        } else if (name == "sun_too_bright") {
            s.config = base(setup, WeatherPreset::clear);
            s.config.sun_luminance_cd_m2 = 2.0e10;  // ~13x the real high sun: clips even f/16 1/8000 s
            s.time = noon;
            s.note = "sun disc 2e10 cd/m2";
        } else if (name == "env_map") {
            if (!setup.env_map) throw std::invalid_argument("bench: scene env_map needs --env-map FILE.exr");
            s.config = base(setup, WeatherPreset::clear);
            s.config.env_map = setup.env_map;
            s.time = noon;
            s.note = setup.env_map->path.filename().string();
        } else {
            std::string known;
            for (const auto& n : all_scene_names()) known += (known.empty() ? "" : ", ") + n;
            throw std::invalid_argument("bench: unknown scene '" + name + "' (known: " + known + ")");
        }
        scenes.push_back(std::move(s));
    }
    return scenes;
}

}  // namespace skyprobe::bench
