// The daemon's configuration: one JSON file (documented key by key in config/README.md, example
// in config/skyprobed.example.json). Parsing is strict: unknown keys, wrong types and values out
// of range are all reported at once, each naming its JSON key path and what is allowed.
#pragma once

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/base/json_reader.hpp"
#include "skyprobe/capture/camera_port.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace skyprobe {

struct SiteConfig {
    Site site;                      // latitude_deg, longitude_deg (required), elevation_m
    std::string time_zone = "UTC";  // IANA name, e.g. "Europe/Zurich"; days in the API are in this zone
};

struct SimulatorConfig {
    std::string scene = "clear";  // clear | hazy | scattered | broken | overcast
    std::uint64_t seed = 1;
    int width_px = 1200;  // frame size of the simulated sensor
    int height_px = 800;
    std::string timing = "paper";  // paper (seven frames in about 50 s) | modern (fast transfers)
};

struct CameraConfig {
    std::string backend = "sim";          // sim | gphoto2 (an empty string in the file means sim)
    std::string port = "auto";            // validated with parse_camera_port; only meaningful for gphoto2
    std::string model;                    // optional: the model to pick when several cameras are attached
    ExposureThresholds thresholds;        // underexposed_dn, saturated_dn, reference_white_level_dn, tolerance_pixels
    std::string strategy = "predictive";  // fixed | paper | predictive
    double max_exposure_s = 2.0;
    int iso = 100;
    // The highest ISO the loop raises to when max_exposure_s leaves the sky underexposed; empty: the
    // camera's highest listed ISO up to kDefaultMaxIso.
    std::optional<int> max_iso;
    // Beyond max_iso the loop lengthens frames up to this (flagging the probe long_exposure).
    double long_exposure_cap_s = 8.0;
    SimulatorConfig simulator;
    bool simulated() const { return backend == "sim"; }
};

struct ScheduleConfig {
    double interval_s = 60.0;             // one probe per interval, aligned to the wall clock
    double min_sun_elevation_deg = -6.0;  // capture only while the sun is above this
    // A probe whose sky has a smaller share of pixels with a valid sample is not archived: the
    // catalog records the attempt as sky_unmeasurable.
    double min_valid_sky_fraction = 0.5;
};

struct ClockConfig {
    double speed = 1.0;            // >1 only with the simulator
    std::optional<UtcTime> start;  // only with the simulator; empty = now
};

struct StorageConfig {
    std::filesystem::path data_dir = "/var/lib/skyprobe";
    std::uint64_t min_free_bytes = 5'000'000'000ULL;  // free-space floor (5 GB)
    std::optional<int> max_age_days;                  // empty = keep probes until space runs out
    int keep_raw_days = 0;                            // 0 = raw frames are not kept
};

struct HttpConfig {
    std::string listen = "127.0.0.1:8080";     // HOST:PORT, [IPv6]:PORT; port 0 picks a free port
    std::optional<std::string> control_token;  // bearer token for POST control; empty = control refused
    // A file holding the token instead (the config is world-readable; this file must not be).
    // Read when the config is loaded, into control_token; never printed with the effective config.
    std::optional<std::string> control_token_file;
    bool control_token_from_file = false;  // control_token was read from control_token_file
    // HTTP worker threads run this much nicer than the capture loop, so serving downloads never
    // takes CPU the capture needs (0..19; 0 = same priority).
    int worker_nice = 10;
    // Cap on each EXR/JPEG download, bytes per second; 0 = no cap.
    std::uint64_t download_bytes_per_s = 0;
    // What one client can make the server hold: open connections in all, the bytes of one
    // request's line and headers, of its body, and how long its head may take to arrive.
    int max_connections = 512;
    int max_header_bytes = 16384;
    int max_body_bytes = 65536;
    int header_timeout_s = 10;
};

// TLS to the broker: the CA that signs its certificate, and optionally this client's own pair.
struct MqttTlsConfig {
    std::filesystem::path ca_file;
    std::optional<std::filesystem::path> cert_file;  // with key_file: a client certificate
    std::optional<std::filesystem::path> key_file;
};

// Publishing each probe's summary and the daemon's state to an MQTT broker (optional).
struct MqttConfig {
    std::string host;
    int port = 1883;
    std::string base_topic = "skyprobe";  // topics are BASE/state, BASE/probe, BASE/sun_visible, ...
    bool home_assistant_discovery = true;  // retained config messages under homeassistant/
    std::optional<std::string> username;
    std::optional<std::filesystem::path> password_file;  // its first line is the password
    std::optional<MqttTlsConfig> tls;                     // empty: plain TCP
};

// What the daemon computes from each probe (skyprobe/products) and how a day's series is summarised.
struct ProductsConfig {
    // Isotropic ground reflectance added to illuminance on tilted planes (/illuminance); empty: the
    // sky part only. The four façade figures are always the sky part.
    std::optional<double> ground_albedo;
    // WMO's sunshine threshold of 120 W/m² direct normal irradiance in the probe's unit: lux, at a
    // direct-beam luminous efficacy of 100 lm/W.
    double sunshine_threshold_lx = 12000.0;
    // A day's integrals (exposure, sunshine) do not bridge two probes further apart than this.
    double max_gap_s = 900.0;
    // At start-up, compute the products of archived probes that have none (in the background).
    bool backfill_at_start = true;
};

struct LoggingConfig {
    std::string level = "info";   // trace | debug | info | warn | error | critical | off
    std::string format = "text";  // text | json
};

struct DaemonConfig {
    SiteConfig site;
    CameraConfig camera;
    std::optional<std::filesystem::path> calibration_file;  // required for gphoto2; sim uses its true one
    ScheduleConfig schedule;
    ClockConfig clock;
    StorageConfig storage;
    HttpConfig http;
    std::optional<MqttConfig> mqtt;  // empty: no MQTT
    ProductsConfig products;
    LoggingConfig logging;
};

// A key path ("schedule.interval_s"; "" for the document itself) and what is wrong there.
using ConfigProblem = JsonProblem;

// Every problem found, not just the first. what() lists them one per line, each as
// "SOURCE: KEY: MESSAGE" (SOURCE is the file name, or "config" for an in-memory document).
class ConfigError : public std::runtime_error {
public:
    ConfigError(std::string source, std::vector<ConfigProblem> problems);
    const std::string& source() const { return source_; }
    const std::vector<ConfigProblem>& problems() const { return problems_; }
    // One line per problem, without the source prefix ("KEY: MESSAGE").
    std::vector<std::string> lines() const;

private:
    std::string source_;
    std::vector<ConfigProblem> problems_;
};

// Throws ConfigError. `source` names the document in messages.
DaemonConfig config_from_json(const nlohmann::json& j, const std::string& source = "config");
// Parses JSON text; syntax errors name the source and the line and column.
DaemonConfig parse_config_text(const std::string& text, const std::string& source);
// Reads and parses a file; every error names the file.
DaemonConfig load_config(const std::filesystem::path& path);

// The token in `path`: a regular file (not a symlink) no group or other user may access, one
// line of at least 16 printable characters. Throws std::invalid_argument naming the cause.
std::string read_control_token_file(const std::filesystem::path& path);
// The effective configuration with every default filled in; config_from_json(to_json(c)) == c.
nlohmann::json to_json(const DaemonConfig& c);
// Checks cross-key rules and ranges of an already-built config (e.g. after overrides).
std::vector<ConfigProblem> validate_config(const DaemonConfig& c);

// The command-line overrides skyprobed accepts. Applying them re-validates the result; problems
// name the key path and the option, e.g. "clock.speed (--clock-speed)".
struct ConfigOverrides {
    std::optional<std::string> data_dir;     // --data-dir
    std::optional<std::string> listen;       // --listen
    std::optional<std::string> camera;       // --camera sim|gphoto2
    std::optional<double> clock_speed;       // --clock-speed
    std::optional<std::string> clock_start;  // --clock-start ISO8601
};
DaemonConfig apply_overrides(const DaemonConfig& c, const ConfigOverrides& o);  // throws ConfigError

struct ListenAddress {
    std::string host;  // without brackets for IPv6
    int port = 8080;
};
// "HOST:PORT" or "[V6]:PORT"; throws std::invalid_argument naming the text.
ListenAddress parse_listen_address(const std::string& text);

// Whether `name` is a known IANA time zone. libstdc++ 12 has no std::chrono::locate_zone, so this
// checks for a TZif file under /usr/share/zoneinfo (the tzdata package); "UTC" is always known.
bool is_known_time_zone(const std::string& name);

bool operator==(const DaemonConfig& a, const DaemonConfig& b);

// `skyprobe config check FILE`: the effective config as JSON on `out` (returns 0), or each
// problem as "FILE: KEY: MESSAGE" on `err` (returns 2).
int run_config_check(const std::filesystem::path& path, std::ostream& out, std::ostream& err);

}  // namespace skyprobe
