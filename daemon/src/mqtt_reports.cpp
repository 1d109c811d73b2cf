#include "skyprobe/daemon/mqtt_reports.hpp"

#include <algorithm>

#include "skyprobe/base/clock.hpp"

namespace skyprobe::daemon {

using nlohmann::json;

namespace {

std::string topic(const MqttPublisher& mqtt, const std::string& leaf) { return mqtt.config().base_topic + "/" + leaf; }

// Home Assistant's object ids allow [a-zA-Z0-9_-]: the base topic with everything else as '_'.
std::string node_id(const std::string& base_topic) {
    std::string id = "skyprobe_" + base_topic;
    std::replace_if(
        id.begin(), id.end(),
        [](char c) { return !std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-'; }, '_');
    return id;
}

void publish_json(MqttPublisher& mqtt, const std::string& t, const json& body) {
    mqtt.publish(t, body.dump(-1, ' ', false, json::error_handler_t::replace), true);
}

}  // namespace

void publish_home_assistant_discovery(MqttPublisher& mqtt) {
    if (!mqtt.config().home_assistant_discovery) return;
    const std::string node = node_id(mqtt.config().base_topic);
    const json device{{"identifiers", {node}},
                      {"name", "skyprobe " + mqtt.config().base_topic},
                      {"manufacturer", "skyprobe"},
                      {"model", "all-sky HDR probe"}};
    auto config = [&](const std::string& name, const std::string& object, const std::string& state_leaf,
                      const std::string& value_template) {
        return json{{"name", name},
                    {"unique_id", node + "_" + object},
                    {"object_id", node + "_" + object},
                    {"state_topic", topic(mqtt, state_leaf)},
                    {"value_template", value_template},
                    {"availability_topic", topic(mqtt, "availability")},
                    {"device", device}};
    };
    json ghi = config("Global horizontal illuminance", "ghi", "products", "{{ value_json.ghi_lx }}");
    ghi["unit_of_measurement"] = "lx";
    ghi["device_class"] = "illuminance";
    ghi["state_class"] = "measurement";
    publish_json(mqtt, "homeassistant/sensor/" + node + "/ghi/config", ghi);
    json clouds =
        config("Cloud cover", "cloud_cover", "products",
               "{{ none if value_json.cloud_fraction is none else (value_json.cloud_fraction * 100) | round(1) }}");
    clouds["unit_of_measurement"] = "%";
    clouds["state_class"] = "measurement";
    publish_json(mqtt, "homeassistant/sensor/" + node + "/cloud_cover/config", clouds);
    json sun = config("Sun visible", "sun_visible", "products", "{{ 'ON' if value_json.sun_visible else 'OFF' }}");
    sun["device_class"] = "light";
    publish_json(mqtt, "homeassistant/binary_sensor/" + node + "/sun_visible/config", sun);
    publish_json(mqtt, "homeassistant/sensor/" + node + "/state/config",
                 config("State", "state", "state", "{{ value_json.state }}"));
}

void publish_state(MqttPublisher& mqtt, const json& state) { publish_json(mqtt, topic(mqtt, "state"), state); }

void publish_probe(MqttPublisher& mqtt, const ProbeRow& row, const std::optional<SkyProducts>& products,
                   const std::string& products_error) {
    const std::string url = "/api/v1/probes/" + std::to_string(row.id);
    publish_json(mqtt, topic(mqtt, "probe"),
                 {{"id", row.id},
                  {"capture_start", format_iso8601_utc(row.capture_start)},
                  {"frame_count", row.frame_count},
                  {"flags", row.flags},
                  {"simulated", row.simulated},
                  {"sun", {{"azimuth_deg", row.sun_azimuth_deg}, {"elevation_deg", row.sun_elevation_deg}}},
                  {"url", url}});
    auto value = [](const auto& measured) { return measured.value ? json(*measured.value) : json(nullptr); };
    json body{{"id", row.id}, {"capture_start", format_iso8601_utc(row.capture_start)}, {"url", url + "/products"}};
    if (products) {
        body["ghi_lx"] = value(products->illuminance.ghi_lx);
        body["dhi_lx"] = value(products->illuminance.dhi_lx);
        body["dni_lx"] = value(products->illuminance.dni_lx);
        body["cloud_fraction"] = value(products->clouds.fraction);
        body["sun_visible"] = value(products->sun.visible);
    } else {
        for (const char* k : {"ghi_lx", "dhi_lx", "dni_lx", "cloud_fraction", "sun_visible"}) body[k] = nullptr;
        body["products_error"] = products_error;
    }
    publish_json(mqtt, topic(mqtt, "products"), body);
}

}  // namespace skyprobe::daemon
