// What skyprobed publishes over MQTT, as retained JSON under the configured base topic:
//   BASE/availability  "online" / "offline" (the broker's will when the connection drops)
//   BASE/state         the daemon's state after every change
//   BASE/probe         the newest probe's summary
//   BASE/products      what the newest probe measured (GHI, whether the sun is visible)
// and, with home_assistant_discovery, Home Assistant's discovery configs under homeassistant/.
#pragma once

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/daemon/mqtt_publisher.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {

// Home Assistant's discovery messages (retained) for the sensors: GHI, sun visible, state.
void publish_home_assistant_discovery(MqttPublisher& mqtt);
void publish_state(MqttPublisher& mqtt, const nlohmann::json& state);
// `view` is the probe's /api/v1/probes/{id}/view answer (its measured sun); `ghi_lx` its global
// horizontal illuminance (hdr/integrals.hpp).
void publish_probe(MqttPublisher& mqtt, const ProbeRow& row, const nlohmann::json& view,
                   std::optional<double> ghi_lx);

}  // namespace skyprobe::daemon
