#include "skyprobe/config/config.hpp"

#include <gtest/gtest.h>

#include <sys/stat.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace skyprobe {
namespace {

using nlohmann::json;

const std::filesystem::path kExample = std::filesystem::path(SKYPROBE_SOURCE_DIR) / "config/skyprobed.example.json";

json minimal() { return json{{"site", {{"latitude_deg", 47.0}, {"longitude_deg", 8.0}}}}; }

// The problems of a config that must fail; fails the test if it parses.
std::vector<ConfigProblem> problems_of(const json& j) {
    try {
        (void)config_from_json(j, "test.json");
    } catch (const ConfigError& e) {
        return e.problems();
    }
    ADD_FAILURE() << "config unexpectedly valid: " << j.dump();
    return {};
}

// The one problem at `key_path`, whose message must contain every word in `expect`.
void expect_problem(const json& j, const std::string& key_path, const std::vector<std::string>& expect) {
    const auto problems = problems_of(j);
    auto it =
        std::find_if(problems.begin(), problems.end(), [&](const ConfigProblem& p) { return p.key_path == key_path; });
    ASSERT_NE(it, problems.end()) << "no problem at " << key_path << " for " << j.dump();
    for (const auto& word : expect)
        EXPECT_NE(it->message.find(word), std::string::npos) << it->message << " lacks " << word;
}

class TempDir {
public:
    TempDir() {
        std::string templ = (std::filesystem::temp_directory_path() / "skyprobe-config-XXXXXX").string();
        path_ = ::mkdtemp(templ.data());
    }
    ~TempDir() { std::filesystem::remove_all(path_); }
    const std::filesystem::path& path() const { return path_; }
    std::filesystem::path write(const std::string& name, const std::string& text) const {
        std::ofstream(path_ / name) << text;
        return path_ / name;
    }

private:
    std::filesystem::path path_;
};

TEST(Config, ExampleLoadsAndRunsOnTheSimulator) {
    const DaemonConfig c = load_config(kExample);
    EXPECT_EQ(c.camera.backend, "sim");
    EXPECT_TRUE(c.camera.simulated());
    EXPECT_EQ(c.site.time_zone, "Europe/Zurich");
    EXPECT_EQ(c.http.listen, "127.0.0.1:8080");
}

TEST(Config, ExampleListsEveryKeyOfTheEffectiveConfig) {
    // Every key the daemon understands appears in the example, so the example documents them all.
    std::ifstream in(kExample);
    const json example = json::parse(in);
    const json example_keys = example.flatten();
    const json effective_keys = to_json(load_config(kExample)).flatten();
    EXPECT_EQ(example_keys.size(), effective_keys.size());
    for (auto it = effective_keys.begin(); it != effective_keys.end(); ++it)
        EXPECT_TRUE(example_keys.contains(it.key())) << it.key();
}

TEST(Config, ReadmeDocumentsEveryKey) {
    std::ifstream in(std::filesystem::path(SKYPROBE_SOURCE_DIR) / "config/README.md");
    std::stringstream readme;
    readme << in.rdbuf();
    const json keys = to_json(load_config(kExample)).flatten();
    for (auto it = keys.begin(); it != keys.end(); ++it) {
        std::string key = it.key().substr(1);
        std::replace(key.begin(), key.end(), '/', '.');
        EXPECT_NE(readme.str().find("`" + key + "`"), std::string::npos) << key << " undocumented";
    }
}

TEST(Config, DefaultsFillEverythingButTheSite) {
    const DaemonConfig c = config_from_json(minimal());
    EXPECT_EQ(c.camera.backend, "sim");
    EXPECT_EQ(c.camera.strategy, "predictive");
    EXPECT_EQ(c.camera.port, "auto");
    EXPECT_DOUBLE_EQ(c.schedule.interval_s, 60.0);
    EXPECT_DOUBLE_EQ(c.schedule.min_sun_elevation_deg, -6.0);
    EXPECT_DOUBLE_EQ(c.clock.speed, 1.0);
    EXPECT_FALSE(c.clock.start);
    EXPECT_EQ(c.storage.min_free_bytes, 5'000'000'000ULL);
    EXPECT_FALSE(c.storage.max_age_days);
    EXPECT_EQ(c.storage.keep_raw_days, 0);
    EXPECT_EQ(c.http.listen, "127.0.0.1:8080");
    EXPECT_FALSE(c.http.control_token);
    EXPECT_EQ(c.site.time_zone, "UTC");
    EXPECT_EQ(c.logging.level, "info");
    EXPECT_FALSE(c.calibration_file);
}

TEST(Config, EmptyBackendMeansSimulator) {
    json j = minimal();
    j["camera"]["backend"] = "";
    EXPECT_EQ(config_from_json(j).camera.backend, "sim");
}

TEST(Config, RoundTripThroughEffectiveJson) {
    json j = minimal();
    j["site"]["time_zone"] = "America/New_York";
    j["camera"]["simulator"]["scene"] = "overcast";
    j["camera"]["thresholds"]["tolerance_pixels"] = 3;
    j["clock"] = {{"speed", 600}, {"start", "2026-06-21T03:30:00Z"}};
    j["storage"] = {{"data_dir", "/tmp/x"}, {"max_age_days", 30}, {"keep_raw_days", 2}, {"min_free_bytes", 123}};
    j["http"]["control_token"] = "0123456789abcdef-token";
    j["http"]["download_bytes_per_s"] = 1 << 20;
    const DaemonConfig c = config_from_json(j);
    const DaemonConfig again = config_from_json(to_json(c));
    EXPECT_TRUE(c == again);
    EXPECT_EQ(to_json(c), to_json(again));
    EXPECT_EQ(again.clock.start, parse_iso8601("2026-06-21T03:30:00Z"));
    EXPECT_EQ(again.storage.max_age_days, 30);
}

TEST(Config, SiteIsRequired) {
    expect_problem(json::object(), "site", {"required"});
    expect_problem(json{{"site", {{"latitude_deg", 1.0}}}}, "site.longitude_deg", {"required"});
}

TEST(Config, UnknownKeysNameThePathAndTheAllowedKeys) {
    json j = minimal();
    j["schedule"]["intervall_s"] = 60;
    expect_problem(j, "schedule.intervall_s", {"unknown key", "interval_s", "min_sun_elevation_deg"});
    json top = minimal();
    top["extra"] = 1;
    expect_problem(top, "extra", {"unknown key", "storage"});
    json deep = minimal();
    deep["camera"]["simulator"]["color"] = "blue";
    expect_problem(deep, "camera.simulator.color", {"unknown key", "scene"});
}

TEST(Config, WrongTypesNameThePathAndTheType) {
    json j = minimal();
    j["schedule"]["interval_s"] = "60";
    expect_problem(j, "schedule.interval_s", {"must be a number", "string"});
    json k = minimal();
    k["camera"]["iso"] = 100.5;
    expect_problem(k, "camera.iso", {"integer"});
    json l = minimal();
    l["storage"] = "here";
    expect_problem(l, "storage", {"must be an object"});
    json m = minimal();
    m["storage"]["min_free_bytes"] = -1;
    expect_problem(m, "storage.min_free_bytes", {"between"});
    json n = minimal();
    n["http"]["listen"] = 8080;
    expect_problem(n, "http.listen", {"must be a string"});
    EXPECT_FALSE(problems_of(json::array()).empty());
}

TEST(Config, OutOfRangeValuesNameTheRange) {
    json j = minimal();
    j["schedule"]["interval_s"] = 0.5;
    expect_problem(j, "schedule.interval_s", {"between 1 and 86400"});
    json lat = minimal();
    lat["site"]["latitude_deg"] = 91;
    expect_problem(lat, "site.latitude_deg", {"between -90 and 90"});
    json elev = minimal();
    elev["schedule"]["min_sun_elevation_deg"] = -100;
    expect_problem(elev, "schedule.min_sun_elevation_deg", {"-90"});
    json t = minimal();
    t["camera"]["thresholds"]["underexposed_dn"] = 9500;
    expect_problem(t, "camera.thresholds.underexposed_dn", {"below", "saturated_dn"});
    json age = minimal();
    age["storage"]["max_age_days"] = 0;
    expect_problem(age, "storage.max_age_days", {"between 1 and 36500"});
    json raw = minimal();
    raw["storage"]["keep_raw_days"] = -1;
    expect_problem(raw, "storage.keep_raw_days", {"between 0"});
    json speed = minimal();
    speed["clock"]["speed"] = 0.5;
    expect_problem(speed, "clock.speed", {"between 1 and 100000"});
}

TEST(Config, EnumsListTheAllowedValues) {
    json j = minimal();
    j["camera"]["strategy"] = "clever";
    expect_problem(j, "camera.strategy", {"\"fixed\"", "\"paper\"", "\"predictive\"", "clever"});
    json b = minimal();
    b["camera"]["backend"] = "usb";
    expect_problem(b, "camera.backend", {"\"sim\"", "\"gphoto2\""});
    json s = minimal();
    s["camera"]["simulator"]["scene"] = "rainy";
    expect_problem(s, "camera.simulator.scene", {"overcast"});
    json l = minimal();
    l["logging"]["level"] = "loud";
    expect_problem(l, "logging.level", {"\"warn\""});
    json f = minimal();
    f["logging"]["format"] = "xml";
    expect_problem(f, "logging.format", {"\"json\""});
}

TEST(Config, AllProblemsAreReportedAtOnce) {
    json j = minimal();
    j["schedule"]["interval_s"] = -1;
    j["camera"]["strategy"] = "x";
    j["nope"] = true;
    j["http"]["listen"] = "localhost";
    EXPECT_GE(problems_of(j).size(), 4U);
    try {
        (void)config_from_json(j, "my.json");
        FAIL();
    } catch (const ConfigError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("my.json: schedule.interval_s:"), std::string::npos) << what;
        EXPECT_NE(what.find("my.json: camera.strategy:"), std::string::npos) << what;
        EXPECT_NE(what.find("my.json: nope:"), std::string::npos) << what;
        EXPECT_NE(what.find("my.json: http.listen:"), std::string::npos) << what;
    }
}

TEST(Config, TimeZonesAreChecked) {
    json j = minimal();
    j["site"]["time_zone"] = "Mars/Olympus_Mons";
    expect_problem(j, "site.time_zone", {"IANA"});
    json dots = minimal();
    dots["site"]["time_zone"] = "../../etc/passwd";
    expect_problem(dots, "site.time_zone", {"IANA"});
    EXPECT_TRUE(is_known_time_zone("UTC"));
    if (std::filesystem::exists("/usr/share/zoneinfo/Europe/Zurich")) {
        EXPECT_TRUE(is_known_time_zone("Europe/Zurich"));
    }
    EXPECT_FALSE(is_known_time_zone("Europe"));  // a directory, not a zone
}

TEST(Config, SimulatorOnlyClockAndCalibrationRules) {
    json j = minimal();
    j["camera"]["backend"] = "gphoto2";
    j["clock"] = {{"speed", 600}, {"start", "2026-06-21T03:30:00Z"}};
    const auto problems = problems_of(j);
    auto has = [&](const std::string& key) {
        return std::any_of(problems.begin(), problems.end(), [&](const ConfigProblem& p) { return p.key_path == key; });
    };
    EXPECT_TRUE(has("clock.speed"));
    EXPECT_TRUE(has("clock.start"));
    EXPECT_TRUE(has("calibration_file"));
    json ok = minimal();
    ok["camera"]["backend"] = "gphoto2";
    ok["calibration_file"] = "/etc/skyprobe/calibration.json";
    ok["camera"]["port"] = "usb:001,004";
    EXPECT_NO_THROW((void)config_from_json(ok));
    json bad_start = minimal();
    bad_start["clock"]["start"] = "2026-06-21 03:30";
    expect_problem(bad_start, "clock.start", {"ISO-8601"});
}

// A start the nanosecond clock cannot hold (it ends in 2262) is refused, not wrapped around.
TEST(Config, ClockStartBeyondTheClocksRangeIsRefused) {
    for (const char* start : {"9999-12-31T23:59:59Z", "2262-04-12T00:00:00Z", "1600-01-01T00:00:00Z"}) {
        json j = minimal();
        j["clock"]["start"] = start;
        expect_problem(j, "clock.start", {"2262"});
    }
    json ok = minimal();
    ok["clock"]["start"] = "2262-04-10T00:00:00Z";
    EXPECT_NO_THROW((void)config_from_json(ok));
}

// A number beyond a double is a ConfigError naming it and where, not an uncaught exception.
TEST(Config, NumberTooLargeForADoubleIsAClearError) {
    const std::string text =
        "{\"site\": {\"latitude_deg\": 47, \"longitude_deg\": 8},\n \"clock\": {\"speed\": 1e400}}";
    try {
        (void)parse_config_text(text, "big.json");
        FAIL() << "1e400 accepted";
    } catch (const ConfigError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("1e400"), std::string::npos) << what;
        EXPECT_NE(what.find("too large"), std::string::npos) << what;
        EXPECT_NE(what.find("line 2"), std::string::npos) << what;
    }
}

// The control token from its own file: read when owner-only, refused (naming the mode) when
// group or others may read it, and never printed with the effective config.
TEST(Config, ControlTokenFileIsModeCheckedAndNeverPrinted) {
    TempDir dir;
    const std::string token = "0123456789abcdef-from-file";
    const auto file = dir.write("token", token + "\n");
    ASSERT_EQ(::chmod(file.c_str(), 0600), 0);
    json j = minimal();
    j["http"]["control_token_file"] = file.string();
    const DaemonConfig c = config_from_json(j);
    EXPECT_EQ(c.http.control_token, token);
    EXPECT_EQ(to_json(c).dump().find(token), std::string::npos);
    EXPECT_NO_THROW((void)config_from_json(to_json(c)));  // the effective config loads again

    ASSERT_EQ(::chmod(file.c_str(), 0640), 0);
    expect_problem(j, "http.control_token_file", {"0640", "chmod 0600"});
    ASSERT_EQ(::chmod(file.c_str(), 0604), 0);
    expect_problem(j, "http.control_token_file", {"0604"});

    const auto short_token = dir.write("short", "abc\n");
    ASSERT_EQ(::chmod(short_token.c_str(), 0600), 0);
    j["http"]["control_token_file"] = short_token.string();
    expect_problem(j, "http.control_token_file", {"at least 16"});

    j["http"]["control_token_file"] = (dir.path() / "missing").string();
    expect_problem(j, "http.control_token_file", {"cannot open"});

    ASSERT_EQ(::chmod(file.c_str(), 0600), 0);
    j["http"]["control_token_file"] = file.string();
    j["http"]["control_token"] = "another-token-inline-0123";
    expect_problem(j, "http.control_token_file", {"not both"});
}

// The HTTP server's per-client bounds are checked like every other key.
TEST(Config, HttpBoundsAreRangeChecked) {
    for (const auto& [key, value] : std::vector<std::pair<std::string, int>>{
             {"max_connections", 0}, {"max_header_bytes", 100}, {"max_body_bytes", -1}, {"header_timeout_s", 0}}) {
        json j = minimal();
        j["http"][key] = value;
        expect_problem(j, "http." + key, {"between"});
    }
}

TEST(Config, CameraPorts) {
    EXPECT_EQ(parse_camera_port("auto").kind, CameraPort::Kind::automatic);
    const CameraPort usb = parse_camera_port("usb:001,004");
    EXPECT_EQ(usb.kind, CameraPort::Kind::usb);
    EXPECT_EQ(usb.usb_bus, 1);
    EXPECT_EQ(usb.usb_device, 4);
    EXPECT_EQ(usb.to_string(), "usb:001,004");
    const CameraPort ip = parse_camera_port("ptpip:192.168.1.20");
    EXPECT_EQ(ip.host, "192.168.1.20");
    EXPECT_EQ(ip.port, 15740);
    EXPECT_EQ(ip.event_port, 15740);
    const CameraPort ip2 = parse_camera_port("ptpip:127.0.0.1:15741:15742");
    EXPECT_EQ(ip2.port, 15741);
    EXPECT_EQ(ip2.event_port, 15742);
    EXPECT_EQ(parse_camera_port(ip2.to_string()).to_string(), ip2.to_string());
    EXPECT_EQ(parse_camera_port("ptpip:[::1]:15740").host, "::1");
    for (const char* bad : {"usb", "usb:1", "usb:a,b", "ptpip:", "ptpip:host:0", "ptpip:host:99999", "serial:1", ""})
        EXPECT_THROW((void)parse_camera_port(bad), std::invalid_argument) << bad;
    json j = minimal();
    j["camera"]["port"] = "usb:1";
    expect_problem(j, "camera.port", {"usb:BUS,DEV", "ptpip:HOST"});
}

TEST(Config, ListenAddresses) {
    EXPECT_EQ(parse_listen_address("127.0.0.1:8080").port, 8080);
    EXPECT_EQ(parse_listen_address("0.0.0.0:0").port, 0);
    EXPECT_EQ(parse_listen_address("[::1]:9000").host, "::1");
    for (const char* bad : {"127.0.0.1", ":8080", "host:70000", "host:http", "[::1:80"})
        EXPECT_THROW((void)parse_listen_address(bad), std::invalid_argument) << bad;
}

TEST(Config, ShortControlTokensAreRefused) {
    json j = minimal();
    j["http"]["control_token"] = "secret";
    expect_problem(j, "http.control_token", {"at least 16"});
    json n = minimal();
    n["http"]["control_token"] = nullptr;
    EXPECT_FALSE(config_from_json(n).http.control_token);
}

TEST(Config, HttpPriorityAndDownloadCapAreCheckedAndReachTheConfig) {
    json j = minimal();
    j["http"]["worker_nice"] = 19;
    j["http"]["download_bytes_per_s"] = 4000000;
    const DaemonConfig c = config_from_json(j);
    EXPECT_EQ(c.http.worker_nice, 19);
    EXPECT_EQ(c.http.download_bytes_per_s, 4000000U);
    EXPECT_EQ(config_from_json(minimal()).http.worker_nice, 10);  // nicer than capture by default
    json nasty = minimal();
    nasty["http"]["worker_nice"] = -5;  // would make HTTP outrank the capture loop
    expect_problem(nasty, "http.worker_nice", {"between 0 and 19"});
    json tiny = minimal();
    tiny["http"]["download_bytes_per_s"] = 100;
    expect_problem(tiny, "http.download_bytes_per_s", {"65536"});
    json text = minimal();
    text["http"]["download_bytes_per_s"] = "1M";
    expect_problem(text, "http.download_bytes_per_s", {"integer"});
}

TEST(Config, ProductsKeysAreCheckedAndReachTheConfig) {
    const DaemonConfig defaults = config_from_json(minimal());
    EXPECT_FALSE(defaults.products.ground_albedo);
    EXPECT_EQ(defaults.products.sunshine_threshold_lx, 12000.0);
    EXPECT_TRUE(defaults.products.backfill_at_start);
    json j = minimal();
    j["products"] = {{"ground_albedo", 0.25}, {"sunshine_threshold_lx", 10500}, {"max_gap_s", 600},
                     {"backfill_at_start", false}};
    const DaemonConfig c = config_from_json(j);
    EXPECT_EQ(c.products.ground_albedo, 0.25);
    EXPECT_EQ(c.products.sunshine_threshold_lx, 10500.0);
    EXPECT_EQ(c.products.max_gap_s, 600.0);
    EXPECT_FALSE(c.products.backfill_at_start);
    EXPECT_TRUE(c == config_from_json(to_json(c)));
    json albedo = minimal();
    albedo["products"]["ground_albedo"] = 1.5;
    expect_problem(albedo, "products.ground_albedo", {"between 0 and 1"});
    json gap = minimal();
    gap["products"]["max_gap_s"] = 0;
    expect_problem(gap, "products.max_gap_s", {"between 1 and 86400"});
    json flag = minimal();
    flag["products"]["backfill_at_start"] = "yes";
    expect_problem(flag, "products.backfill_at_start", {"true or false"});
}

TEST(Config, SyntaxErrorsNameTheFileLineAndColumn) {
    TempDir dir;
    const auto file = dir.write("broken.json", "{\n  \"site\": {\n    \"latitude_deg\": 4x\n  }\n}\n");
    try {
        (void)load_config(file);
        FAIL();
    } catch (const ConfigError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find(file.string()), std::string::npos) << what;
        EXPECT_NE(what.find("line 3"), std::string::npos) << what;
        EXPECT_NE(what.find("column"), std::string::npos) << what;
    }
}

TEST(Config, MissingFileNamesTheFile) {
    try {
        (void)load_config("/nonexistent/skyprobe.json");
        FAIL();
    } catch (const ConfigError& e) {
        EXPECT_NE(std::string(e.what()).find("/nonexistent/skyprobe.json"), std::string::npos);
        EXPECT_NE(std::string(e.what()).find("cannot open"), std::string::npos);
    }
}

TEST(Config, DuplicateKeysAreErrors) {
    TempDir dir;
    const auto file = dir.write(
        "dup.json",
        R"({"site": {"latitude_deg": 1, "longitude_deg": 2}, "schedule": {"interval_s": 60, "interval_s": 30}})");
    try {
        (void)load_config(file);
        FAIL();
    } catch (const ConfigError& e) {
        ASSERT_FALSE(e.problems().empty());
        EXPECT_EQ(e.problems().front().key_path, "schedule.interval_s");
        EXPECT_NE(e.problems().front().message.find("more than once"), std::string::npos);
    }
}

TEST(Config, OverridesAreValidatedAndNameTheOption) {
    const DaemonConfig base = config_from_json(minimal());
    ConfigOverrides o;
    o.data_dir = "/tmp/data";
    o.listen = "127.0.0.1:0";
    o.clock_speed = 600;
    o.clock_start = "2026-06-21T03:30:00Z";
    const DaemonConfig c = apply_overrides(base, o);
    EXPECT_EQ(c.storage.data_dir, "/tmp/data");
    EXPECT_DOUBLE_EQ(c.clock.speed, 600);
    EXPECT_EQ(c.clock.start, parse_iso8601("2026-06-21T03:30:00Z"));

    ConfigOverrides real_camera = o;
    real_camera.camera = "gphoto2";
    try {
        (void)apply_overrides(base, real_camera);
        FAIL();
    } catch (const ConfigError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("clock.speed (--clock-speed)"), std::string::npos) << what;
        EXPECT_NE(what.find("clock.start (--clock-start)"), std::string::npos) << what;
    }
    ConfigOverrides bad_listen;
    bad_listen.listen = "nowhere";
    EXPECT_THROW((void)apply_overrides(base, bad_listen), ConfigError);
}

TEST(Config, CheckCommandPrintsTheEffectiveConfigOrTheErrors) {
    std::ostringstream out, err;
    EXPECT_EQ(run_config_check(kExample, out, err), 0);
    EXPECT_TRUE(err.str().empty());
    const json printed = json::parse(out.str());
    EXPECT_EQ(printed, to_json(load_config(kExample)));

    TempDir dir;
    const auto bad = dir.write("bad.json", R"({"site": {"latitude_deg": 100, "longitude_deg": 0}, "typo": 1})");
    std::ostringstream out2, err2;
    EXPECT_EQ(run_config_check(bad, out2, err2), 2);
    EXPECT_TRUE(out2.str().empty());
    EXPECT_NE(err2.str().find(bad.string() + ": site.latitude_deg:"), std::string::npos) << err2.str();
    EXPECT_NE(err2.str().find(bad.string() + ": typo: unknown key"), std::string::npos) << err2.str();
}

TEST(Config, GainAndMeasurabilityKeysAreCheckedAgainstTheirNeighbours) {
    const DaemonConfig defaults = config_from_json(minimal(), "test.json");
    EXPECT_FALSE(defaults.camera.max_iso.has_value());
    EXPECT_DOUBLE_EQ(defaults.camera.long_exposure_cap_s, 8.0);
    EXPECT_DOUBLE_EQ(defaults.schedule.min_valid_sky_fraction, 0.5);
    json j = minimal();
    j["camera"]["iso"] = 400;
    j["camera"]["max_iso"] = 200;
    expect_problem(j, "camera.max_iso", {"at least camera.iso", "400", "200"});
    json cap = minimal();
    cap["camera"]["max_exposure_s"] = 4.0;
    cap["camera"]["long_exposure_cap_s"] = 2.0;
    expect_problem(cap, "camera.long_exposure_cap_s", {"at least camera.max_exposure_s"});
    json share = minimal();
    share["schedule"]["min_valid_sky_fraction"] = 1.5;
    expect_problem(share, "schedule.min_valid_sky_fraction", {"between 0 and 1"});
    json ok = minimal();
    ok["camera"]["max_iso"] = 1600;
    const DaemonConfig c = config_from_json(ok, "test.json");
    ASSERT_TRUE(c.camera.max_iso.has_value());
    EXPECT_EQ(*c.camera.max_iso, 1600);
    EXPECT_EQ(to_json(c)["camera"]["max_iso"], 1600);
    EXPECT_TRUE(to_json(defaults)["camera"]["max_iso"].is_null());
}

// The optional mqtt block: defaults, TLS's port, the round trip, and every check with its key path.
json with_mqtt(const json& mqtt) {
    json j = minimal();
    j["mqtt"] = mqtt;
    return j;
}

struct ScratchFile {
    std::filesystem::path path =
        std::filesystem::temp_directory_path() / ("skyprobe-mqtt-config-" + std::to_string(::getpid()));
    ScratchFile() { std::ofstream(path) << "secret\n"; }
    ~ScratchFile() { std::filesystem::remove(path); }
};

TEST(MqttConfig, AbsentOrNullMeansNoMqtt) {
    EXPECT_FALSE(config_from_json(minimal()).mqtt);
    EXPECT_FALSE(config_from_json(with_mqtt(nullptr)).mqtt);
}

TEST(MqttConfig, DefaultsAndTheTlsPort) {
    const DaemonConfig c = config_from_json(with_mqtt({{"host", "broker.local"}}));
    ASSERT_TRUE(c.mqtt);
    EXPECT_EQ(c.mqtt->port, 1883);
    EXPECT_EQ(c.mqtt->base_topic, "skyprobe");
    EXPECT_TRUE(c.mqtt->home_assistant_discovery);
    EXPECT_FALSE(c.mqtt->tls);
    ScratchFile ca;
    const DaemonConfig t = config_from_json(with_mqtt({{"host", "broker.local"}, {"tls", {{"ca_file", ca.path.string()}}}}));
    EXPECT_EQ(t.mqtt->port, 8883);
    const DaemonConfig p = config_from_json(
        with_mqtt({{"host", "broker.local"}, {"port", 1884}, {"tls", {{"ca_file", ca.path.string()}}}}));
    EXPECT_EQ(p.mqtt->port, 1884);
}

TEST(MqttConfig, RoundTripsThroughTheEffectiveJson) {
    ScratchFile file;
    const DaemonConfig c = config_from_json(with_mqtt({{"host", "10.0.0.2"},
                                                       {"port", 8883},
                                                       {"base_topic", "roof/sky"},
                                                       {"home_assistant_discovery", false},
                                                       {"username", "skyprobe"},
                                                       {"password_file", file.path.string()},
                                                       {"tls",
                                                        {{"ca_file", file.path.string()},
                                                         {"cert_file", file.path.string()},
                                                         {"key_file", file.path.string()}}}}));
    EXPECT_EQ(config_from_json(to_json(c)), c);
    EXPECT_EQ(to_json(c)["mqtt"]["base_topic"], "roof/sky");
    EXPECT_EQ(to_json(c)["mqtt"]["tls"]["key_file"], file.path.string());
}

TEST(MqttConfig, EveryProblemNamesItsKey) {
    expect_problem(with_mqtt(json::object()), "mqtt.host", {"required"});
    expect_problem(with_mqtt({{"host", "bad host!"}}), "mqtt.host", {"host name"});
    expect_problem(with_mqtt({{"host", "h"}, {"port", 0}}), "mqtt.port", {"between"});
    expect_problem(with_mqtt({{"host", "h"}, {"port", "1883"}}), "mqtt.port", {"integer"});
    expect_problem(with_mqtt({{"host", "h"}, {"base_topic", "sky/#"}}), "mqtt.base_topic", {"'#'"});
    expect_problem(with_mqtt({{"host", "h"}, {"base_topic", "/sky"}}), "mqtt.base_topic", {"leading"});
    expect_problem(with_mqtt({{"host", "h"}, {"home_assistant_discovery", "yes"}}), "mqtt.home_assistant_discovery", {"true or false"});
    expect_problem(with_mqtt({{"host", "h"}, {"password_file", "/nonexistent/pw"}, {"username", "u"}}),
                   "mqtt.password_file", {"cannot read"});
    ScratchFile file;
    expect_problem(with_mqtt({{"host", "h"}, {"password_file", file.path.string()}}), "mqtt.password_file", {"username"});
    expect_problem(with_mqtt({{"host", "h"}, {"tls", json::object()}}), "mqtt.tls.ca_file", {"required"});
    expect_problem(with_mqtt({{"host", "h"}, {"tls", {{"ca_file", file.path.string()}, {"cert_file", file.path.string()}}}}),
                   "mqtt.tls.key_file", {"together"});
    expect_problem(with_mqtt({{"host", "h"}, {"qos", 2}}), "mqtt.qos", {"unknown key"});
}

}  // namespace
}  // namespace skyprobe
