// The config's rules beyond types: ranges, choices, cross-key rules and files that must be
// readable, each problem naming its key path.
#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "control_token.hpp"
#include "skyprobe/base/host_port.hpp"
#include "skyprobe/base/time_zone.hpp"
#include "skyprobe/config/config.hpp"

namespace skyprobe {

namespace {

const std::vector<std::string> kBackends = {"sim", "gphoto2"};
const std::vector<std::string> kScenes = {"clear", "hazy", "scattered", "broken", "overcast"};
const std::vector<std::string> kTimings = {"paper", "modern"};
const std::vector<std::string> kLogLevels = {"trace", "debug", "info", "warn", "error", "critical", "off"};
const std::vector<std::string> kLogFormats = {"text", "json"};

std::string join(const std::vector<std::string>& items, const char* separator = ", ") {
    std::string out;
    for (const auto& item : items) {
        if (!out.empty()) out += separator;
        out += item;
    }
    return out;
}

std::string one_of(const std::vector<std::string>& allowed) {
    std::vector<std::string> quoted;
    for (const auto& a : allowed) quoted.push_back("\"" + a + "\"");
    return "one of " + join(quoted);
}

std::string format_number(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
}

bool contains(const std::vector<std::string>& set, const std::string& v) {
    return std::find(set.begin(), set.end(), v) != set.end();
}

class Checker {
public:
    explicit Checker(std::vector<ConfigProblem>& problems) : problems_(problems) {}

    void range(const std::string& path, double v, double lo, double hi, const char* unit = "") {
        if (!(v >= lo && v <= hi))  // also rejects NaN
            add(path, "must be between " + format_number(lo) + " and " + format_number(hi) + unit + ", not " +
                          format_number(v));
    }
    void range_int(const std::string& path, long long v, long long lo, long long hi) {
        if (v < lo || v > hi)
            add(path, "must be an integer between " + std::to_string(lo) + " and " + std::to_string(hi) + ", not " +
                          std::to_string(v));
    }
    void choice(const std::string& path, const std::string& v, const std::vector<std::string>& allowed) {
        if (!contains(allowed, v)) add(path, "must be " + one_of(allowed) + ", not \"" + v + "\"");
    }
    void add(const std::string& path, const std::string& message) { problems_.push_back({path, message}); }

private:
    std::vector<ConfigProblem>& problems_;
};

}  // namespace

// Known: the system's zoneinfo has a well-formed TZif file of that name (the daemon's own reader).
bool is_known_time_zone(const std::string& name) {
    try {
        (void)TimeZone::load(name);
        return true;
    } catch (const std::invalid_argument&) {
        return false;
    }
}

namespace {

void check_readable(Checker& check, const std::string& path, const std::filesystem::path& file) {
    if (file.empty()) return check.add(path, "must be a file path, not empty");
    std::ifstream in(file);
    if (!in) check.add(path, "cannot read " + file.string() + ": " + std::strerror(errno));
}

void check_mqtt(Checker& check, const MqttConfig& m) {
    if (m.host.empty() || !valid_host(m.host))
        check.add("mqtt.host", "must be a host name or an IP address, not \"" + m.host + "\"");
    check.range_int("mqtt.port", m.port, 1, 65535);
    const std::string& base = m.base_topic;
    if (base.empty() || base.front() == '/' || base.back() == '/' || base.find_first_of("+#") != std::string::npos ||
        base.find('\0') != std::string::npos)
        check.add("mqtt.base_topic",
                  "must be a topic like \"skyprobe\" or \"roof/sky\": not empty, no leading or "
                  "trailing '/', no '+' or '#', not \"" +
                      base + "\"");
    if (m.username && m.username->empty()) check.add("mqtt.username", "must be null or a non-empty name");
    if (m.password_file) {
        if (!m.username) check.add("mqtt.password_file", "needs mqtt.username (a password alone is not sent)");
        check_readable(check, "mqtt.password_file", *m.password_file);
    }
    if (m.tls) {
        check_readable(check, "mqtt.tls.ca_file", m.tls->ca_file);
        if (m.tls->cert_file.has_value() != m.tls->key_file.has_value())
            check.add(m.tls->cert_file ? "mqtt.tls.key_file" : "mqtt.tls.cert_file",
                      "cert_file and key_file go together (a client certificate and its key)");
        if (m.tls->cert_file) check_readable(check, "mqtt.tls.cert_file", *m.tls->cert_file);
        if (m.tls->key_file) check_readable(check, "mqtt.tls.key_file", *m.tls->key_file);
    }
}

}  // namespace

std::vector<ConfigProblem> validate_config(const DaemonConfig& c) {
    std::vector<ConfigProblem> problems;
    Checker check(problems);
    check.range("site.latitude_deg", c.site.site.latitude_deg, -90, 90, "°");
    check.range("site.longitude_deg", c.site.site.longitude_deg, -180, 180, "°");
    check.range("site.elevation_m", c.site.site.elevation_m, -500, 9000, " m");
    if (!is_known_time_zone(c.site.time_zone))
        check.add("site.time_zone", "\"" + c.site.time_zone +
                                        "\" is not a known IANA time zone (e.g. \"UTC\", \"Europe/Zurich\"; "
                                        "checked against /usr/share/zoneinfo)");

    const CameraConfig& cam = c.camera;
    check.choice("camera.backend", cam.backend, kBackends);
    try {
        (void)parse_camera_port(cam.port);
    } catch (const std::invalid_argument& e) {
        check.add("camera.port", e.what());
    }
    const ExposureThresholds& t = cam.thresholds;
    check.range_int("camera.thresholds.reference_white_level_dn", t.reference_white_level_dn, 255, 65535);
    check.range_int("camera.thresholds.saturated_dn", t.saturated_dn, 2, t.reference_white_level_dn);
    check.range_int("camera.thresholds.underexposed_dn", t.underexposed_dn, 1, 65535);
    if (t.underexposed_dn >= t.saturated_dn)
        check.add("camera.thresholds.underexposed_dn", "must be below camera.thresholds.saturated_dn (" +
                                                           std::to_string(t.saturated_dn) + "), not " +
                                                           std::to_string(t.underexposed_dn));
    check.range_int("camera.thresholds.tolerance_pixels", t.tolerance_pixels, 0, 100'000'000);
    check.choice("camera.strategy", cam.strategy, daemon_strategy_names());
    check.range("camera.max_exposure_s", cam.max_exposure_s, 1e-5, 60, " s");
    check.range_int("camera.iso", cam.iso, 25, 409600);
    if (cam.max_iso) {
        check.range_int("camera.max_iso", *cam.max_iso, 25, 409600);
        if (*cam.max_iso < cam.iso)
            check.add("camera.max_iso", "must be at least camera.iso (" + std::to_string(cam.iso) + "), not " +
                                            std::to_string(*cam.max_iso));
    }
    check.range("camera.long_exposure_cap_s", cam.long_exposure_cap_s, 1e-5, 60, " s");
    if (cam.long_exposure_cap_s < cam.max_exposure_s)
        check.add("camera.long_exposure_cap_s", "must be at least camera.max_exposure_s");
    check.choice("camera.simulator.scene", cam.simulator.scene, kScenes);
    check.range_int("camera.simulator.width_px", cam.simulator.width_px, 64, 16384);
    check.range_int("camera.simulator.height_px", cam.simulator.height_px, 64, 16384);
    check.choice("camera.simulator.timing", cam.simulator.timing, kTimings);

    if (cam.backend == "gphoto2" && !c.calibration_file)
        check.add("calibration_file", "is required when camera.backend is \"gphoto2\" (the simulator brings its own)");
    if (c.calibration_file && c.calibration_file->empty())
        check.add("calibration_file", "must be a path or null, not an empty string");

    check.range("schedule.interval_s", c.schedule.interval_s, 1, 86400, " s");
    check.range("schedule.min_sun_elevation_deg", c.schedule.min_sun_elevation_deg, -90, 90, "°");
    check.range("schedule.min_valid_sky_fraction", c.schedule.min_valid_sky_fraction, 0, 1, "");

    check.range("clock.speed", c.clock.speed, 1, 100000);
    if (cam.backend != "sim") {
        if (c.clock.speed != 1.0)
            check.add("clock.speed", "must be 1 with camera.backend \"" + cam.backend +
                                         "\": only the simulator can run on an accelerated clock");
        if (c.clock.start)
            check.add("clock.start", "must be null with camera.backend \"" + cam.backend +
                                         "\": only the simulator can start at another time");
    }

    if (c.storage.data_dir.empty()) check.add("storage.data_dir", "must be a directory path, not empty");
    if (c.storage.max_age_days) check.range_int("storage.max_age_days", *c.storage.max_age_days, 1, 36500);
    check.range_int("storage.keep_raw_days", c.storage.keep_raw_days, 0, 36500);

    try {
        (void)parse_listen_address(c.http.listen);
    } catch (const std::invalid_argument& e) {
        check.add("http.listen", e.what());
    }
    check.range_int("http.worker_nice", c.http.worker_nice, 0, 19);
    if (c.products.ground_albedo) check.range("products.ground_albedo", *c.products.ground_albedo, 0.0, 1.0);
    check.range("products.sunshine_threshold_lx", c.products.sunshine_threshold_lx, 1.0, 200000.0, " lx");
    check.range("products.max_gap_s", c.products.max_gap_s, 1.0, 86400.0, " s");
    // Below 64 KiB/s a single probe download would take an hour: surely a typo for a larger value.
    if (c.http.download_bytes_per_s != 0 && c.http.download_bytes_per_s < 65536) {
        check.add("http.download_bytes_per_s", "must be 0 (no cap) or at least 65536 bytes per second, got " +
                                                   std::to_string(c.http.download_bytes_per_s));
    }
    // The gate holds up to max_connections x max_header_bytes; a head must fit a socket's
    // default receive buffer, and the open connections the default limit of file descriptors.
    check.range_int("http.max_connections", c.http.max_connections, 1, 4096);
    check.range_int("http.max_header_bytes", c.http.max_header_bytes, 1024, 65536);
    check.range_int("http.max_body_bytes", c.http.max_body_bytes, 0, 1048576);
    check.range_int("http.header_timeout_s", c.http.header_timeout_s, 1, 300);
    if (c.http.control_token_file && c.http.control_token && !c.http.control_token_from_file) {
        check.add("http.control_token_file", "give either http.control_token or http.control_token_file, not both");
    }
    if (c.http.control_token) {
        const std::string& token = *c.http.control_token;
        if (!is_usable_control_token(token))
            check.add("http.control_token", "must be null (control disabled) or at least " +
                                                std::to_string(kMinControlTokenLength) +
                                                " printable characters without spaces (a short token is guessable)");
    }
    if (c.mqtt) check_mqtt(check, *c.mqtt);
    check.choice("logging.level", c.logging.level, kLogLevels);
    check.choice("logging.format", c.logging.format, kLogFormats);
    return problems;
}

}  // namespace skyprobe
