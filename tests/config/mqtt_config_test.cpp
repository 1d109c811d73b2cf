// The optional mqtt block: defaults, TLS's port, the round trip, and every check with its key path.
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "skyprobe/config/config.hpp"

namespace skyprobe {
namespace {

using nlohmann::json;

json with_mqtt(const json& mqtt) {
    return json{{"site", {{"latitude_deg", 47.0}, {"longitude_deg", 8.0}}}, {"mqtt", mqtt}};
}

std::vector<ConfigProblem> problems_of(const json& j) {
    try {
        (void)config_from_json(j, "test.json");
    } catch (const ConfigError& e) {
        return e.problems();
    }
    ADD_FAILURE() << "config unexpectedly valid: " << j.dump();
    return {};
}

void expect_problem(const json& j, const std::string& key_path, const std::string& word) {
    const auto problems = problems_of(j);
    const auto it = std::find_if(problems.begin(), problems.end(), [&](const auto& p) { return p.key_path == key_path; });
    ASSERT_NE(it, problems.end()) << "no problem at " << key_path << " for " << j.dump();
    EXPECT_NE(it->message.find(word), std::string::npos) << it->message;
}

struct ScratchFile {
    std::filesystem::path path =
        std::filesystem::temp_directory_path() / ("skyprobe-mqtt-config-" + std::to_string(::getpid()));
    ScratchFile() { std::ofstream(path) << "secret\n"; }
    ~ScratchFile() { std::filesystem::remove(path); }
};

TEST(MqttConfig, AbsentOrNullMeansNoMqtt) {
    EXPECT_FALSE(config_from_json(json{{"site", {{"latitude_deg", 47.0}, {"longitude_deg", 8.0}}}}).mqtt);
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
    expect_problem(with_mqtt(json::object()), "mqtt.host", "required");
    expect_problem(with_mqtt({{"host", "bad host!"}}), "mqtt.host", "host name");
    expect_problem(with_mqtt({{"host", "h"}, {"port", 0}}), "mqtt.port", "between");
    expect_problem(with_mqtt({{"host", "h"}, {"port", "1883"}}), "mqtt.port", "integer");
    expect_problem(with_mqtt({{"host", "h"}, {"base_topic", "sky/#"}}), "mqtt.base_topic", "'#'");
    expect_problem(with_mqtt({{"host", "h"}, {"base_topic", "/sky"}}), "mqtt.base_topic", "leading");
    expect_problem(with_mqtt({{"host", "h"}, {"home_assistant_discovery", "yes"}}), "mqtt.home_assistant_discovery",
                   "true or false");
    expect_problem(with_mqtt({{"host", "h"}, {"password_file", "/nonexistent/pw"}, {"username", "u"}}),
                   "mqtt.password_file", "cannot read");
    ScratchFile file;
    expect_problem(with_mqtt({{"host", "h"}, {"password_file", file.path.string()}}), "mqtt.password_file", "username");
    expect_problem(with_mqtt({{"host", "h"}, {"tls", json::object()}}), "mqtt.tls.ca_file", "required");
    expect_problem(with_mqtt({{"host", "h"}, {"tls", {{"ca_file", file.path.string()}, {"cert_file", file.path.string()}}}}),
                   "mqtt.tls.key_file", "together");
    expect_problem(with_mqtt({{"host", "h"}, {"qos", 2}}), "mqtt.qos", "unknown key");
}

}  // namespace
}  // namespace skyprobe
