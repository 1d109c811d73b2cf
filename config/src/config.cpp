#include "skyprobe/config/config.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "skyprobe/base/time_zone.hpp"

namespace skyprobe {

namespace {

using nlohmann::json;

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

const char* json_type_name(const json& v) {
    if (v.is_null()) return "null";
    if (v.is_boolean()) return "a boolean";
    if (v.is_number_integer() || v.is_number_unsigned()) return "an integer";
    if (v.is_number_float()) return "a number";
    if (v.is_string()) return "a string";
    if (v.is_array()) return "an array";
    return "an object";
}

std::string format_number(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
}

// Reads one JSON object strictly: every key read is remembered, and finish() reports the rest
// as unknown, listing the keys that are allowed.
class ObjectReader {
public:
    ObjectReader(const json* object, std::string path, std::vector<ConfigProblem>& problems)
        : object_(object), path_(std::move(path)), problems_(problems) {
        if (object_ != nullptr && !object_->is_object()) {
            problem(path_, std::string("must be an object, not ") + json_type_name(*object_));
            object_ = nullptr;
        }
    }

    ObjectReader child(const std::string& key) {
        allowed_.push_back(key);
        return ObjectReader(find(key), key_path(key), problems_);
    }

    void number(const std::string& key, double& out) {
        const json* v = take(key);
        if (v == nullptr) return;
        if (!v->is_number()) return wrong_type(key, *v, "a number");
        out = v->get<double>();
    }

    template <typename Int>
    void integer(const std::string& key, Int& out) {
        const json* v = take(key);
        if (v == nullptr) return;
        if (!v->is_number_integer() && !v->is_number_unsigned()) return wrong_type(key, *v, "an integer");
        if (v->is_number_unsigned()) {
            const auto u = v->get<std::uint64_t>();
            if (u > static_cast<std::uint64_t>(std::numeric_limits<Int>::max()))
                return problem(key_path(key), "must be at most " + std::to_string(std::numeric_limits<Int>::max()));
            out = static_cast<Int>(u);
            return;
        }
        const auto s = v->get<std::int64_t>();
        if (s < static_cast<std::int64_t>(std::numeric_limits<Int>::min()) ||
            (s > 0 && static_cast<std::uint64_t>(s) > static_cast<std::uint64_t>(std::numeric_limits<Int>::max())))
            return problem(key_path(key), "must be between " + std::to_string(std::numeric_limits<Int>::min()) +
                                              " and " + std::to_string(std::numeric_limits<Int>::max()));
        out = static_cast<Int>(s);
    }

    template <typename Int>
    void optional_integer(const std::string& key, std::optional<Int>& out) {
        optional_value(key, out, [&](Int& value) { integer(key, value); });
    }

    void optional_number(const std::string& key, std::optional<double>& out) {
        optional_value(key, out, [&](double& value) { number(key, value); });
    }

    void boolean(const std::string& key, bool& out) {
        const json* v = take(key);
        if (v == nullptr) return;
        if (!v->is_boolean()) return wrong_type(key, *v, "true or false");
        out = v->get<bool>();
    }

    void string(const std::string& key, std::string& out) {
        const json* v = take(key);
        if (v == nullptr) return;
        if (!v->is_string()) return wrong_type(key, *v, "a string");
        out = v->get<std::string>();
    }

    void optional_string(const std::string& key, std::optional<std::string>& out) {
        optional_value(key, out, [&](std::string& value) { string(key, value); });
    }

    // Marks `key` as allowed and tells whether it is present with a null value.
    bool is_null(const std::string& key) {
        const json* v = find(key);
        if (v == nullptr || !v->is_null()) return false;
        allowed_.push_back(key);
        return true;
    }

    bool present(const std::string& key) const { return find(key) != nullptr; }

    void require(const std::string& key) {
        if (object_ != nullptr && find(key) == nullptr) problem(key_path(key), "is required");
    }

    void finish() {
        if (object_ == nullptr) return;
        for (const auto& [key, value] : object_->items()) {
            if (std::find(allowed_.begin(), allowed_.end(), key) == allowed_.end()) {
                std::vector<std::string> sorted = allowed_;
                std::sort(sorted.begin(), sorted.end());
                sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
                problem(key_path(key), "unknown key (allowed here: " + join(sorted) + ")");
            }
        }
    }

    std::string key_path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

private:
    const json* find(const std::string& key) const {
        if (object_ == nullptr) return nullptr;
        auto it = object_->find(key);
        return it == object_->end() ? nullptr : &*it;
    }
    const json* take(const std::string& key) {
        allowed_.push_back(key);
        return find(key);
    }
    // null clears `out`, an absent key leaves it as it is, any other value is read by `read` and
    // kept only when reading it raised no problem.
    template <typename T, typename Read>
    void optional_value(const std::string& key, std::optional<T>& out, Read read) {
        if (is_null(key)) {
            out.reset();
            return;
        }
        if (find(key) == nullptr) {
            allowed_.push_back(key);
            return;
        }
        T value{};
        const auto before = problems_.size();
        read(value);
        if (problems_.size() == before) out = value;
    }
    void wrong_type(const std::string& key, const json& v, const char* expected) {
        problem(key_path(key), std::string("must be ") + expected + ", not " + json_type_name(v));
    }
    void problem(const std::string& path, const std::string& message) { problems_.push_back({path, message}); }

    const json* object_;
    std::string path_;
    std::vector<ConfigProblem>& problems_;
    std::vector<std::string> allowed_;
};

const std::vector<std::string> kBackends = {"sim", "gphoto2"};
const std::vector<std::string> kScenes = {"clear", "hazy", "scattered", "broken", "overcast"};
const std::vector<std::string> kTimings = {"paper", "modern"};
const std::vector<std::string> kLogLevels = {"trace", "debug", "info", "warn", "error", "critical", "off"};
const std::vector<std::string> kLogFormats = {"text", "json"};
constexpr std::size_t kMinTokenLength = 16;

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

void read_site(ObjectReader r, SiteConfig& s) {
    r.require("latitude_deg");
    r.require("longitude_deg");
    r.number("latitude_deg", s.site.latitude_deg);
    r.number("longitude_deg", s.site.longitude_deg);
    r.number("elevation_m", s.site.elevation_m);
    r.string("time_zone", s.time_zone);
    r.finish();
}

void read_camera(ObjectReader r, CameraConfig& c) {
    r.string("backend", c.backend);
    if (c.backend.empty()) c.backend = "sim";
    r.string("port", c.port);
    r.string("model", c.model);
    {
        ObjectReader t = r.child("thresholds");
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
        ObjectReader s = r.child("simulator");
        s.string("scene", c.simulator.scene);
        s.integer("seed", c.simulator.seed);
        s.integer("width_px", c.simulator.width_px);
        s.integer("height_px", c.simulator.height_px);
        s.string("timing", c.simulator.timing);
        s.finish();
    }
    r.finish();
}

void read_clock(ObjectReader r, ClockConfig& c, std::vector<ConfigProblem>& problems) {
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

void read_storage(ObjectReader r, StorageConfig& s) {
    std::string data_dir = s.data_dir.string();
    r.string("data_dir", data_dir);
    s.data_dir = data_dir;
    r.integer("min_free_bytes", s.min_free_bytes);
    r.optional_integer("max_age_days", s.max_age_days);
    r.integer("keep_raw_days", s.keep_raw_days);
    r.finish();
}

std::optional<std::filesystem::path> optional_path(ObjectReader& r, const std::string& key) {
    std::optional<std::string> text;
    r.optional_string(key, text);
    if (!text) return std::nullopt;
    return std::filesystem::path(*text);
}

// An absent or null block leaves `out` empty (no MQTT).
void read_mqtt(ObjectReader& root, std::optional<MqttConfig>& out) {
    if (root.is_null("mqtt")) {  // allowed, null
        out.reset();
        return;
    }
    if (!root.present("mqtt")) {
        root.child("mqtt");  // allowed, absent
        out.reset();
        return;
    }
    ObjectReader r = root.child("mqtt");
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
        ObjectReader t = r.child("tls");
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
    ObjectReader root(&j, "", problems);
    if (!j.is_object()) return;
    root.require("site");
    read_site(root.child("site"), c.site);
    read_camera(root.child("camera"), c.camera);
    std::optional<std::string> calibration;
    root.optional_string("calibration_file", calibration);
    if (calibration) c.calibration_file = *calibration;
    {
        ObjectReader s = root.child("schedule");
        s.number("interval_s", c.schedule.interval_s);
        s.number("min_sun_elevation_deg", c.schedule.min_sun_elevation_deg);
        s.number("min_valid_sky_fraction", c.schedule.min_valid_sky_fraction);
        s.finish();
    }
    read_clock(root.child("clock"), c.clock, problems);
    read_storage(root.child("storage"), c.storage);
    read_mqtt(root, c.mqtt);
    {
        ObjectReader h = root.child("http");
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
        ObjectReader p = root.child("products");
        p.optional_number("ground_albedo", c.products.ground_albedo);
        p.number("sunshine_threshold_lx", c.products.sunshine_threshold_lx);
        p.number("max_gap_s", c.products.max_gap_s);
        p.boolean("backfill_at_start", c.products.backfill_at_start);
        p.finish();
    }
    {
        ObjectReader l = root.child("logging");
        l.string("level", c.logging.level);
        l.string("format", c.logging.format);
        l.finish();
    }
    root.finish();
}

// nlohmann reports a byte offset; people want a line and a column.
std::string line_column(const std::string& text, std::size_t byte_position) {
    std::size_t line = 1;
    std::size_t column = 1;
    const std::size_t end = std::min(byte_position > 0 ? byte_position - 1 : 0, text.size());
    for (std::size_t i = 0; i < end; ++i) {
        if (text[i] == '\n') {
            ++line;
            column = 1;
        } else {
            ++column;
        }
    }
    return "line " + std::to_string(line) + ", column " + std::to_string(column);
}

// JSON allows duplicate keys and nlohmann keeps the last one silently; a config with two
// "interval_s" is almost certainly a mistake, so it is reported.
std::vector<ConfigProblem> find_duplicate_keys(const std::string& text) {
    std::vector<ConfigProblem> problems;
    struct Level {
        std::set<std::string> keys;
        std::string path;
        std::string pending_key;
        bool is_object;
    };
    std::vector<Level> stack;
    std::string last_key;
    auto child_path = [&](const std::string& key) {
        if (stack.empty() || stack.back().path.empty()) return key;
        return stack.back().path + "." + key;
    };
    json::parser_callback_t cb = [&](int, json::parse_event_t event, json& parsed) {
        switch (event) {
            case json::parse_event_t::object_start:
            case json::parse_event_t::array_start: {
                std::string path = stack.empty()            ? std::string()
                                   : stack.back().is_object ? child_path(last_key)
                                                            : stack.back().path + "[]";
                stack.push_back({{}, path, {}, event == json::parse_event_t::object_start});
                break;
            }
            case json::parse_event_t::object_end:
            case json::parse_event_t::array_end:
                if (!stack.empty()) stack.pop_back();
                break;
            case json::parse_event_t::key:
                last_key = parsed.get<std::string>();
                if (!stack.empty() && !stack.back().keys.insert(last_key).second)
                    problems.push_back({child_path(last_key), "appears more than once"});
                break;
            case json::parse_event_t::value:
                break;
        }
        return true;
    };
    try {
        const json discarded = json::parse(text, cb);
        (void)discarded;
    } catch (const json::exception&) {
        // Syntax errors are reported by the main parse.
    }
    return problems;
}

}  // namespace

ConfigError::ConfigError(std::string source, std::vector<ConfigProblem> problems)
    : std::runtime_error([&] {
          std::string message;
          for (const auto& p : problems) {
              if (!message.empty()) message += "\n";
              message +=
                  source + ": " + (p.key_path.empty() ? std::string("(document)") : p.key_path) + ": " + p.message;
          }
          return message;
      }()),
      source_(std::move(source)),
      problems_(std::move(problems)) {}

std::vector<std::string> ConfigError::lines() const {
    std::vector<std::string> out;
    for (const auto& p : problems_)
        out.push_back((p.key_path.empty() ? std::string("(document)") : p.key_path) + ": " + p.message);
    return out;
}

std::string CameraPort::to_string() const {
    switch (kind) {
        case Kind::automatic:
            return "auto";
        case Kind::usb: {
            char buffer[32];
            std::snprintf(buffer, sizeof buffer, "usb:%03d,%03d", usb_bus, usb_device);
            return buffer;
        }
        case Kind::ptpip: {
            const bool v6 = host.find(':') != std::string::npos;
            return "ptpip:" + (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port) + ":" +
                   std::to_string(event_port);
        }
    }
    return "auto";
}

namespace {

bool is_digit(char ch) { return ch >= '0' && ch <= '9'; }

int parse_port_number(const std::string& text, const std::string& whole, bool allow_zero) {
    if (text.empty() || text.size() > 5 || !std::all_of(text.begin(), text.end(), is_digit))
        throw std::invalid_argument("\"" + whole + "\": port \"" + text + "\" is not a number between " +
                                    (allow_zero ? "0" : "1") + " and 65535");
    const int v = std::stoi(text);
    if (v > 65535 || (!allow_zero && v == 0))
        throw std::invalid_argument("\"" + whole + "\": port " + text + " is not between " + (allow_zero ? "0" : "1") +
                                    " and 65535");
    return v;
}

bool valid_host(const std::string& host) {
    if (host.empty() || host.size() > 253) return false;
    return std::all_of(host.begin(), host.end(), [](char ch) {
        return std::isalnum(static_cast<unsigned char>(ch)) || ch == '.' || ch == '-' || ch == ':';
    });
}

// Splits "HOST:REST" or "[V6]:REST"; returns host and the text after the first ':' following it.
std::pair<std::string, std::string> split_host(const std::string& text, const std::string& whole) {
    if (!text.empty() && text[0] == '[') {
        const auto close = text.find(']');
        if (close == std::string::npos) throw std::invalid_argument("\"" + whole + "\": missing ']' after IPv6 host");
        std::string host = text.substr(1, close - 1);
        std::string rest = text.substr(close + 1);
        if (!rest.empty() && rest[0] != ':') throw std::invalid_argument("\"" + whole + "\": expected ':' after ']'");
        return {host, rest.empty() ? std::string() : rest.substr(1)};
    }
    const auto colon = text.find(':');
    if (colon == std::string::npos) return {text, {}};
    return {text.substr(0, colon), text.substr(colon + 1)};
}

}  // namespace

CameraPort parse_camera_port(const std::string& text) {
    const std::string forms = " (expected \"auto\", \"usb:BUS,DEV\" or \"ptpip:HOST[:PORT[:EVENTPORT]]\")";
    CameraPort p;
    if (text == "auto") return p;
    if (text.rfind("usb:", 0) == 0) {
        const std::string rest = text.substr(4);
        const auto comma = rest.find(',');
        auto is_number = [](const std::string& s) {
            return !s.empty() && s.size() <= 3 && std::all_of(s.begin(), s.end(), is_digit);
        };
        if (comma == std::string::npos || !is_number(rest.substr(0, comma)) || !is_number(rest.substr(comma + 1)))
            throw std::invalid_argument("\"" + text + "\": USB ports are usb:BUS,DEV with numbers 0-999" + forms);
        p.kind = CameraPort::Kind::usb;
        p.usb_bus = std::stoi(rest.substr(0, comma));
        p.usb_device = std::stoi(rest.substr(comma + 1));
        return p;
    }
    if (text.rfind("ptpip:", 0) == 0) {
        auto [host, rest] = split_host(text.substr(6), text);
        if (!valid_host(host))
            throw std::invalid_argument("\"" + text + "\": bad PTP/IP host \"" + host + "\"" + forms);
        p.kind = CameraPort::Kind::ptpip;
        p.host = host;
        if (!rest.empty()) {
            const auto colon = rest.find(':');
            p.port = parse_port_number(rest.substr(0, colon), text, false);
            p.event_port = colon == std::string::npos ? p.port : parse_port_number(rest.substr(colon + 1), text, false);
        }
        return p;
    }
    throw std::invalid_argument("\"" + text + "\" is not a camera port" + forms);
}

ListenAddress parse_listen_address(const std::string& text) {
    auto [host, port] = split_host(text, text);
    if (host.empty() || !valid_host(host))
        throw std::invalid_argument("\"" + text +
                                    "\" is not HOST:PORT (e.g. \"127.0.0.1:8080\", \"0.0.0.0:8080\", "
                                    "\"[::1]:8080\")");
    if (port.empty()) throw std::invalid_argument("\"" + text + "\": missing \":PORT\" (e.g. \"127.0.0.1:8080\")");
    return {host, parse_port_number(port, text, true)};
}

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
    if (m.host.empty() || !valid_host(m.host)) check.add("mqtt.host", "must be a host name or an IP address, not \"" + m.host + "\"");
    check.range_int("mqtt.port", m.port, 1, 65535);
    const std::string& base = m.base_topic;
    if (base.empty() || base.front() == '/' || base.back() == '/' || base.find_first_of("+#") != std::string::npos ||
        base.find('\0') != std::string::npos)
        check.add("mqtt.base_topic", "must be a topic like \"skyprobe\" or \"roof/sky\": not empty, no leading or "
                                     "trailing '/', no '+' or '#', not \"" + base + "\"");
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
        const bool printable = std::all_of(token.begin(), token.end(), [](char ch) { return ch > ' ' && ch < 127; });
        if (token.size() < kMinTokenLength || !printable)
            check.add("http.control_token", "must be null (control disabled) or at least " +
                                                std::to_string(kMinTokenLength) +
                                                " printable characters without spaces (a short token is guessable)");
    }
    if (c.mqtt) check_mqtt(check, *c.mqtt);
    check.choice("logging.level", c.logging.level, kLogLevels);
    check.choice("logging.format", c.logging.format, kLogFormats);
    return problems;
}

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
        j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::parse_error& e) {
        std::string what = e.what();
        // "[json.exception.parse_error.101] parse error at line 3, column 5: syntax error ..." -> keep the cause.
        const auto colon = what.find(": ");
        const std::string cause = colon == std::string::npos ? what : what.substr(colon + 2);
        throw ConfigError(source, {{"", "invalid JSON at " + line_column(text, e.byte) + ": " + cause}});
    } catch (const nlohmann::json::out_of_range& e) {
        // "number overflow parsing '1e400'": a number beyond a double; say where it is.
        const std::string what = e.what();
        const auto open = what.find('\'');
        const auto close = what.rfind('\'');
        const std::string number =
            open != std::string::npos && close > open ? what.substr(open + 1, close - open - 1) : "";
        const auto at = number.empty() ? std::string::npos : text.find(number);
        throw ConfigError(source, {{"", "number " + (number.empty() ? std::string("") : number + " ") +
                                            (at == std::string::npos ? "" : "at " + line_column(text, at + 1) + " ") +
                                            "is too large for a double"}});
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

std::string read_control_token_file(const std::filesystem::path& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0) throw std::invalid_argument("cannot open '" + path.string() + "': " + std::strerror(errno));
    struct stat st {};
    std::string token;
    const bool stat_ok = ::fstat(fd, &st) == 0;
    if (stat_ok && S_ISREG(st.st_mode) && (st.st_mode & 077) == 0 && st.st_size <= 4096) {
        token.resize(static_cast<std::size_t>(st.st_size));
        const ssize_t n = ::read(fd, token.data(), token.size());
        token.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
    }
    ::close(fd);
    if (!stat_ok || !S_ISREG(st.st_mode)) throw std::invalid_argument("'" + path.string() + "' is not a regular file");
    if ((st.st_mode & 077) != 0) {
        char mode[8];
        std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
        throw std::invalid_argument("'" + path.string() + "' has mode " + mode +
                                    ": group and others may access it; chmod 0600 (owner only)");
    }
    if (st.st_size > 4096) throw std::invalid_argument("'" + path.string() + "' is larger than 4096 bytes");
    while (!token.empty() && (token.back() == '\n' || token.back() == '\r')) token.pop_back();
    const bool printable = std::all_of(token.begin(), token.end(), [](char ch) { return ch > ' ' && ch < 127; });
    if (token.size() < kMinTokenLength || !printable)
        throw std::invalid_argument("'" + path.string() + "' must hold one line of at least " +
                                    std::to_string(kMinTokenLength) + " printable characters without spaces");
    return token;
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

namespace {

nlohmann::json mqtt_json(const MqttConfig& m) {
    using nlohmann::json;
    auto path = [](const std::optional<std::filesystem::path>& p) { return p ? json(p->string()) : json(nullptr); };
    json tls = nullptr;
    if (m.tls)
        tls = {{"ca_file", m.tls->ca_file.string()}, {"cert_file", path(m.tls->cert_file)}, {"key_file", path(m.tls->key_file)}};
    return {{"host", m.host},
            {"port", m.port},
            {"base_topic", m.base_topic},
            {"home_assistant_discovery", m.home_assistant_discovery},
            {"username", m.username ? json(*m.username) : json(nullptr)},
            {"password_file", path(m.password_file)},
            {"tls", tls}};
}

}  // namespace

nlohmann::json to_json(const DaemonConfig& c) {
    using nlohmann::json;
    auto optional_string = [](const auto& v) -> json { return v ? json(*v) : json(nullptr); };
    const CameraConfig& cam = c.camera;
    json j = {
        {"site",
         {{"latitude_deg", c.site.site.latitude_deg},
          {"longitude_deg", c.site.site.longitude_deg},
          {"elevation_m", c.site.site.elevation_m},
          {"time_zone", c.site.time_zone}}},
        {"camera",
         {{"backend", cam.backend},
          {"port", cam.port},
          {"model", cam.model},
          {"thresholds",
           {{"underexposed_dn", cam.thresholds.underexposed_dn},
            {"saturated_dn", cam.thresholds.saturated_dn},
            {"reference_white_level_dn", cam.thresholds.reference_white_level_dn},
            {"tolerance_pixels", cam.thresholds.tolerance_pixels}}},
          {"strategy", cam.strategy},
          {"max_exposure_s", cam.max_exposure_s},
          {"iso", cam.iso},
          {"max_iso", cam.max_iso ? json(*cam.max_iso) : json(nullptr)},
          {"long_exposure_cap_s", cam.long_exposure_cap_s},
          {"simulator",
           {{"scene", cam.simulator.scene},
            {"seed", cam.simulator.seed},
            {"width_px", cam.simulator.width_px},
            {"height_px", cam.simulator.height_px},
            {"timing", cam.simulator.timing}}}}},
        {"calibration_file", c.calibration_file ? json(c.calibration_file->string()) : json(nullptr)},
        {"schedule",
         {{"interval_s", c.schedule.interval_s},
          {"min_sun_elevation_deg", c.schedule.min_sun_elevation_deg},
          {"min_valid_sky_fraction", c.schedule.min_valid_sky_fraction}}},
        {"clock",
         {{"speed", c.clock.speed},
          {"start", c.clock.start ? json(format_iso8601_utc(*c.clock.start)) : json(nullptr)}}},
        {"storage",
         {{"data_dir", c.storage.data_dir.string()},
          {"min_free_bytes", c.storage.min_free_bytes},
          {"max_age_days", c.storage.max_age_days ? json(*c.storage.max_age_days) : json(nullptr)},
          {"keep_raw_days", c.storage.keep_raw_days}}},
        {"http",
         {{"listen", c.http.listen},
          // A token read from its file stays there: the effective config is printed and logged.
          {"control_token", c.http.control_token_from_file ? json(nullptr) : optional_string(c.http.control_token)},
          {"control_token_file", optional_string(c.http.control_token_file)},
          {"worker_nice", c.http.worker_nice},
          {"download_bytes_per_s", c.http.download_bytes_per_s},
          {"max_connections", c.http.max_connections},
          {"max_header_bytes", c.http.max_header_bytes},
          {"max_body_bytes", c.http.max_body_bytes},
          {"header_timeout_s", c.http.header_timeout_s}}},
        {"mqtt", c.mqtt ? mqtt_json(*c.mqtt) : json(nullptr)},
        {"products",
         {{"ground_albedo", c.products.ground_albedo ? json(*c.products.ground_albedo) : json(nullptr)},
          {"sunshine_threshold_lx", c.products.sunshine_threshold_lx},
          {"max_gap_s", c.products.max_gap_s},
          {"backfill_at_start", c.products.backfill_at_start}}},
        {"logging", {{"level", c.logging.level}, {"format", c.logging.format}}},
    };
    return j;
}

bool operator==(const DaemonConfig& a, const DaemonConfig& b) {
    // Every field appears in to_json; comparing there keeps this in step with new keys. Clock
    // starts are compared exactly (to_json rounds them to milliseconds).
    return to_json(a) == to_json(b) && a.clock.start == b.clock.start;
}

DaemonConfig apply_overrides(const DaemonConfig& base, const ConfigOverrides& o) {
    DaemonConfig c = base;
    std::map<std::string, std::string> option_of;
    std::vector<ConfigProblem> problems;
    if (o.data_dir) {
        c.storage.data_dir = *o.data_dir;
        option_of["storage.data_dir"] = "--data-dir";
    }
    if (o.listen) {
        c.http.listen = *o.listen;
        option_of["http.listen"] = "--listen";
    }
    if (o.camera) {
        c.camera.backend = o.camera->empty() ? "sim" : *o.camera;
        option_of["camera.backend"] = "--camera";
    }
    if (o.clock_speed) {
        c.clock.speed = *o.clock_speed;
        option_of["clock.speed"] = "--clock-speed";
    }
    if (o.clock_start) {
        option_of["clock.start"] = "--clock-start";
        try {
            c.clock.start = parse_iso8601(*o.clock_start);
        } catch (const std::exception& e) {
            problems.push_back({"clock.start", std::string("must be an ISO-8601 time with a zone: ") + e.what()});
        }
    }
    for (auto& p : validate_config(c)) problems.push_back(std::move(p));
    if (problems.empty()) return c;
    for (auto& p : problems)
        if (auto it = option_of.find(p.key_path); it != option_of.end()) p.key_path += " (" + it->second + ")";
    throw ConfigError("command line", std::move(problems));
}

int run_config_check(const std::filesystem::path& path, std::ostream& out, std::ostream& err) {
    try {
        const DaemonConfig c = load_config(path);
        out << to_json(c).dump(2) << "\n";
        return 0;
    } catch (const ConfigError& e) {
        for (const auto& line : e.lines()) err << e.source() << ": " << line << "\n";
        return 2;
    }
}

}  // namespace skyprobe
