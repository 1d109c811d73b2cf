// Reading the config document into a DaemonConfig: every key of the schema, read strictly (the
// base's JSON reader), then validated.
#include <fstream>
#include <set>
#include <sstream>

#include "skyprobe/base/json_reader.hpp"
#include "skyprobe/config/config.hpp"

namespace skyprobe {

namespace {

using nlohmann::json;

void read_site(JsonObjectReader r, SiteConfig& s) {
    r.require("latitude_deg");
    r.require("longitude_deg");
    r.number("latitude_deg", s.site.latitude_deg);
    r.number("longitude_deg", s.site.longitude_deg);
    r.number("elevation_m", s.site.elevation_m);
    r.string("time_zone", s.time_zone);
    r.finish();
}

void read_camera(JsonObjectReader r, CameraConfig& c) {
    r.string("backend", c.backend);
    if (c.backend.empty()) c.backend = "sim";
    r.string("port", c.port);
    r.string("model", c.model);
    {
        JsonObjectReader t = r.child("thresholds");
        t.integer("underexposed_dn", c.thresholds.underexposed_dn);
        t.integer("saturated_dn", c.thresholds.saturated_dn);
        t.integer("reference_white_level_dn", c.thresholds.reference_white_level_dn);
        t.integer("tolerance_pixels", c.thresholds.tolerance_pixels);
        t.finish();
    }
    r.string("strategy", c.strategy);
    r.number("max_exposure_s", c.max_exposure_s);
    r.integer("iso", c.iso);
    r.optional_integer("max_iso", c.max_iso);
    r.number("long_exposure_cap_s", c.long_exposure_cap_s);
    {
        JsonObjectReader s = r.child("simulator");
        s.string("scene", c.simulator.scene);
        s.integer("seed", c.simulator.seed);
        s.integer("width_px", c.simulator.width_px);
        s.integer("height_px", c.simulator.height_px);
        s.string("timing", c.simulator.timing);
        s.finish();
    }
    r.finish();
}

void read_clock(JsonObjectReader r, ClockConfig& c, std::vector<ConfigProblem>& problems) {
    r.number("speed", c.speed);
    std::optional<std::string> start;
    r.optional_string("start", start);
    if (start) {
        try {
            c.start = parse_iso8601(*start);
        } catch (const std::exception& e) {
            problems.push_back({r.key_path("start"), std::string("must be an ISO-8601 time with a zone, e.g. "
                                                                 "\"2026-06-21T04:00:00Z\": ") +
                                                         e.what()});
        }
    } else {
        c.start.reset();
    }
    r.finish();
}

void read_storage(JsonObjectReader r, StorageConfig& s) {
    std::string data_dir = s.data_dir.string();
    r.string("data_dir", data_dir);
    s.data_dir = data_dir;
    r.integer("min_free_bytes", s.min_free_bytes);
    r.optional_integer("max_age_days", s.max_age_days);
    r.integer("keep_raw_days", s.keep_raw_days);
    r.finish();
}

std::optional<std::filesystem::path> optional_path(JsonObjectReader& r, const std::string& key) {
    std::optional<std::string> text;
    r.optional_string(key, text);
    if (!text) return std::nullopt;
    return std::filesystem::path(*text);
}

// An absent or null block leaves `out` empty (no MQTT).
void read_mqtt(JsonObjectReader& root, std::optional<MqttConfig>& out) {
    if (root.is_null("mqtt")) {  // allowed, null
        out.reset();
        return;
    }
    if (!root.present("mqtt")) {
        root.child("mqtt");  // allowed, absent
        out.reset();
        return;
    }
    JsonObjectReader r = root.child("mqtt");
    MqttConfig m;
    r.require("host");
    r.string("host", m.host);
    r.integer("port", m.port);
    r.string("base_topic", m.base_topic);
    r.boolean("home_assistant_discovery", m.home_assistant_discovery);
    r.optional_string("username", m.username);
    m.password_file = optional_path(r, "password_file");
    if (!r.present("tls")) {
        r.child("tls");  // allowed, absent: plain TCP
    } else if (!r.is_null("tls")) {
        JsonObjectReader t = r.child("tls");
        MqttTlsConfig tls;
        t.require("ca_file");
        std::string ca;
        t.string("ca_file", ca);
        tls.ca_file = ca;
        tls.cert_file = optional_path(t, "cert_file");
        tls.key_file = optional_path(t, "key_file");
        t.finish();
        m.tls = tls;
        if (!r.present("port")) m.port = 8883;  // MQTT over TLS
    }
    r.finish();
    out = m;
}

void read_document(const json& j, DaemonConfig& c, std::vector<ConfigProblem>& problems) {
    JsonObjectReader root(&j, "", problems);
    if (!j.is_object()) return;
    root.require("site");
    read_site(root.child("site"), c.site);
    read_camera(root.child("camera"), c.camera);
    std::optional<std::string> calibration;
    root.optional_string("calibration_file", calibration);
    if (calibration) c.calibration_file = *calibration;
    {
        JsonObjectReader s = root.child("schedule");
        s.number("interval_s", c.schedule.interval_s);
        s.number("min_sun_elevation_deg", c.schedule.min_sun_elevation_deg);
        s.number("min_valid_sky_fraction", c.schedule.min_valid_sky_fraction);
        s.finish();
    }
    read_clock(root.child("clock"), c.clock, problems);
    read_storage(root.child("storage"), c.storage);
    read_mqtt(root, c.mqtt);
    {
        JsonObjectReader h = root.child("http");
        h.string("listen", c.http.listen);
        h.optional_string("control_token", c.http.control_token);
        h.optional_string("control_token_file", c.http.control_token_file);
        h.integer("worker_nice", c.http.worker_nice);
        h.integer("download_bytes_per_s", c.http.download_bytes_per_s);
        h.integer("max_connections", c.http.max_connections);
        h.integer("max_header_bytes", c.http.max_header_bytes);
        h.integer("max_body_bytes", c.http.max_body_bytes);
        h.integer("header_timeout_s", c.http.header_timeout_s);
        h.finish();
    }
    {
        JsonObjectReader p = root.child("products");
        p.optional_number("ground_albedo", c.products.ground_albedo);
        p.number("sunshine_threshold_lx", c.products.sunshine_threshold_lx);
        p.number("max_gap_s", c.products.max_gap_s);
        p.boolean("backfill_at_start", c.products.backfill_at_start);
        p.finish();
    }
    {
        JsonObjectReader l = root.child("logging");
        l.string("level", c.logging.level);
        l.string("format", c.logging.format);
        l.finish();
    }
    root.finish();
}

}  // namespace

DaemonConfig config_from_json(const nlohmann::json& j, const std::string& source) {
    DaemonConfig c;
    std::vector<ConfigProblem> problems;
    read_document(j, c, problems);
    if (!j.is_object()) throw ConfigError(source, problems);
    // Range checks on values whose type was wrong would repeat the problem with a misleading
    // default, so only keys without a type problem are reported again.
    std::set<std::string> already;
    for (const auto& p : problems) already.insert(p.key_path);
    if (c.http.control_token_file && !c.http.control_token) {
        try {
            c.http.control_token = read_control_token_file(*c.http.control_token_file);
            c.http.control_token_from_file = true;
        } catch (const std::invalid_argument& e) {
            problems.push_back({"http.control_token_file", e.what()});
            already.insert("http.control_token_file");
        }
    }
    for (auto& p : validate_config(c))
        if (!already.count(p.key_path)) problems.push_back(std::move(p));
    if (!problems.empty()) throw ConfigError(source, std::move(problems));
    return c;
}

DaemonConfig parse_config_text(const std::string& text, const std::string& source) {
    nlohmann::json j;
    try {
        j = parse_json_text(text);
    } catch (const JsonSyntaxError& e) {
        throw ConfigError(source, {{"", e.what()}});
    }
    std::vector<ConfigProblem> problems = find_duplicate_keys(text);
    try {
        DaemonConfig c = config_from_json(j, source);
        if (problems.empty()) return c;
    } catch (const ConfigError& e) {
        problems.insert(problems.end(), e.problems().begin(), e.problems().end());
    }
    throw ConfigError(source, std::move(problems));
}

DaemonConfig load_config(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        const int err = errno;
        throw ConfigError(path.string(), {{"", std::string("cannot open: ") + std::strerror(err)}});
    }
    std::ostringstream text;
    text << in.rdbuf();
    if (in.bad()) throw ConfigError(path.string(), {{"", "read error"}});
    return parse_config_text(text.str(), path.string());
}

}  // namespace skyprobe
