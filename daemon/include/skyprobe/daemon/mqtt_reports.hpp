// What skyprobed publishes over MQTT, as retained JSON under the configured base topic:
//   BASE/availability  "online" / "offline" (the broker's will when the connection drops)
//   BASE/state         the daemon's state after every change
//   BASE/probe         the newest probe's summary
//   BASE/products      the newest probe's sky products (GHI, DHI, DNI, cloud fraction, sun visible)
// and, with home_assistant_discovery, Home Assistant's discovery configs under homeassistant/.
#pragma once

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/daemon/mqtt_publisher.hpp"
#include "skyprobe/products/sky_products.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {

// Home Assistant's discovery messages (retained) for the sensors: GHI, cloud cover, sun visible,
// state.
void publish_home_assistant_discovery(MqttPublisher& mqtt);
void publish_state(MqttPublisher& mqtt, const nlohmann::json& state);
// The probe's summary and its products; a figure without a value is null (`products_error` says
// why when there are no products at all).
void publish_probe(MqttPublisher& mqtt, const ProbeRow& row, const std::optional<SkyProducts>& products,
                   const std::string& products_error);

}  // namespace skyprobe::daemon
