// MQTT against a real Mosquitto broker on 127.0.0.1: the daemon in-process on a clear simulated
// morning publishes each probe's summary and products and its state as retained JSON, and Home
// Assistant's discovery configs; a broker that is down never stalls capture (the queue is bounded,
// the publisher reconnects once the broker is up and sends what waited); credentials are used.
#include <httplib.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "daemon/started_service.hpp"
#include "daemon/mosquitto_broker.hpp"
#include "skyprobe/daemon/mqtt_publisher.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

DaemonConfig clear_morning(const fs::path& data, int broker_port) {
    DaemonConfig c = clear_morning_config(data);
    MqttConfig m;
    m.host = "127.0.0.1";
    m.port = broker_port;
    m.base_topic = "roof/sky";
    c.mqtt = m;
    return c;
}

std::string prometheus(Service& s) {
    httplib::Client c("127.0.0.1", s.http_port());
    const auto r = c.Get("/metrics");
    return r ? r->body : "";
}

TEST(Mqtt, EachProbeIsPublishedRetainedWithHomeAssistantDiscovery) {
    TempDir dir("mqtt");
    MosquittoBroker broker(dir.path, free_loopback_port());
    auto service = started_service(clear_morning(dir.path / "data", broker.port()));
    ASSERT_TRUE(wait_for([&] { return service->catalog().totals().probes >= 2; }, 60s));
    service->pause();
    ASSERT_TRUE(wait_for([&] { return service->mqtt_stats()->queued == 0 && service->mqtt_stats()->connected; }, 10s));
    // A subscriber that connects afterwards gets the retained messages.
    Subscriber sub(broker.port());
    const auto probe = sub.wait_for("roof/sky/probe", 10s);
    ASSERT_TRUE(probe);
    EXPECT_TRUE(probe->retained);
    const json p = json::parse(probe->payload);
    EXPECT_EQ(p["url"], "/api/v1/probes/" + std::to_string(p["id"].get<std::int64_t>()));
    EXPECT_TRUE(p["simulated"].get<bool>());

    const auto products = sub.wait_for("roof/sky/products", 5s);
    ASSERT_TRUE(products);
    EXPECT_TRUE(products->retained);
    const json pr = json::parse(products->payload);
    EXPECT_EQ(pr["id"], p["id"]);
    EXPECT_TRUE(pr["sun_visible"].get<bool>());  // a clear morning, the sun three hours up
    EXPECT_GT(pr["ghi_lx"].get<double>(), 10000.0);
    EXPECT_LT(pr["ghi_lx"].get<double>(), 150000.0);
    EXPECT_GT(pr["dni_lx"].get<double>(), pr["dhi_lx"].get<double>());
    EXPECT_LT(pr["cloud_fraction"].get<double>(), 0.05);

    const auto state = sub.wait_for("roof/sky/state", 5s);
    ASSERT_TRUE(state);
    EXPECT_TRUE(state->retained);
    // The pause reaches the broker once the loop has taken it (after a probe in progress).
    EXPECT_TRUE(
        wait_for([&] { return json::parse(sub.messages()["roof/sky/state"].payload)["state"] == "paused"; }, 20s));
    const auto online = sub.wait_for("roof/sky/availability", 5s);
    ASSERT_TRUE(online);
    EXPECT_EQ(online->payload, "online");

    const auto ghi = sub.wait_for("homeassistant/sensor/skyprobe_roof_sky/ghi/config", 5s);
    ASSERT_TRUE(ghi);
    EXPECT_TRUE(ghi->retained);
    const json g = json::parse(ghi->payload);
    EXPECT_EQ(g["state_topic"], "roof/sky/products");
    EXPECT_EQ(g["unit_of_measurement"], "lx");
    EXPECT_EQ(g["device_class"], "illuminance");
    EXPECT_EQ(g["availability_topic"], "roof/sky/availability");
    const auto clouds = sub.wait_for("homeassistant/sensor/skyprobe_roof_sky/cloud_cover/config", 5s);
    ASSERT_TRUE(clouds);
    EXPECT_EQ(json::parse(clouds->payload)["unit_of_measurement"], "%");
    const auto sun = sub.wait_for("homeassistant/binary_sensor/skyprobe_roof_sky/sun_visible/config", 5s);
    ASSERT_TRUE(sun);
    EXPECT_EQ(json::parse(sun->payload)["value_template"], "{{ 'ON' if value_json.sun_visible else 'OFF' }}");

    const std::string metrics = prometheus(*service);
    EXPECT_NE(metrics.find("skyprobe_mqtt_connected 1"), std::string::npos) << metrics;
    EXPECT_NE(metrics.find("skyprobe_mqtt_dropped_total 0"), std::string::npos) << metrics;
    // Stopping says goodbye: the retained availability turns "offline".
    service.reset();
    Subscriber after(broker.port());
    const auto offline = after.wait_for("roof/sky/availability", 5s);
    ASSERT_TRUE(offline);
    EXPECT_EQ(offline->payload, "offline");
}

TEST(Mqtt, ABrokerThatIsDownNeverStallsCaptureAndGetsTheProbesOnceUp) {
    TempDir dir("mqtt-down");
    const int port = free_loopback_port();
    auto service = started_service(clear_morning(dir.path / "data", port));
    ASSERT_TRUE(wait_for([&] { return service->catalog().totals().probes >= 4; }, 60s)) << "capture stalled";
    const MqttStats down = *service->mqtt_stats();
    EXPECT_FALSE(down.connected);
    EXPECT_GT(down.connect_failures, 0u);
    EXPECT_GT(down.queued, 0u);
    EXPECT_EQ(down.published, 0u);
    const std::string metrics = prometheus(*service);
    EXPECT_NE(metrics.find("skyprobe_mqtt_connected 0"), std::string::npos) << metrics;
    // The broker comes up: within the backoff the publisher connects and sends what waited.
    MosquittoBroker broker(dir.path, port);
    ASSERT_TRUE(wait_for([&] { return service->mqtt_stats()->connected; }, 30s));
    service->pause();
    Subscriber sub(port);
    const auto probe = sub.wait_for("roof/sky/probe", 10s);
    ASSERT_TRUE(probe);
    EXPECT_TRUE(probe->retained);
    EXPECT_GT(service->mqtt_stats()->published, 0u);
}

TEST(Mqtt, TheQueueIsBoundedAndDropsTheOldest) {
    MqttConfig m;
    m.host = "127.0.0.1";
    m.port = free_loopback_port();  // nothing listens
    MqttPublisher mqtt(m, {}, MqttTiming{8, 50ms, 200ms});
    for (int i = 0; i < 20; ++i) mqtt.publish("skyprobe/n", std::to_string(i));
    const MqttStats s = mqtt.stats();
    EXPECT_EQ(s.queued, 8u);
    EXPECT_EQ(s.dropped, 12u);
    EXPECT_FALSE(s.connected);
}

TEST(Mqtt, CredentialsFromThePasswordFile) {
    TempDir dir("mqtt-auth");
    const fs::path passwd = dir.path / "broker.passwd";
    const std::string make = "mosquitto_passwd -b -c " + passwd.string() + " skyprobe correct-horse >/dev/null 2>&1";
    ASSERT_EQ(std::system(make.c_str()), 0);
    // Started as root, the broker reads the file as its own user "mosquitto".
    fs::permissions(passwd,
                    fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read);
    MosquittoBroker broker(dir.path, free_loopback_port(),
                           "allow_anonymous false\npassword_file " + passwd.string() + "\n");
    auto connect_with = [&](const std::string& password) {
        const fs::path file = dir.path / ("password-" + password);
        write_text(file, password + "\n");
        MqttConfig m;
        m.host = "127.0.0.1";
        m.port = broker.port();
        m.username = "skyprobe";
        m.password_file = file;
        MqttPublisher mqtt(m, {}, MqttTiming{16, 50ms, 200ms});
        wait_for([&] { return mqtt.stats().connected || mqtt.stats().connect_failures >= 2; }, 10s);
        return mqtt.stats();
    };
    EXPECT_TRUE(connect_with("correct-horse").connected);
    const MqttStats wrong = connect_with("wrong-horse");
    EXPECT_FALSE(wrong.connected);
    EXPECT_GE(wrong.connect_failures, 2u);
}

}  // namespace
}  // namespace skyprobe::daemon
