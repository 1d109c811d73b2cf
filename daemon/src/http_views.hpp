// The JSON the API answers for a catalog row and for the service's status. Internal to the
// daemon's HTTP API.
#pragma once

#include <nlohmann/json.hpp>

#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {

class Service;
struct ServiceStatus;

// A probe's catalog row with its file URLs; `with_frames` adds each frame's settings and times.
nlohmann::json probe_json(const ProbeRow& p, bool with_frames);
// GET /api/v1/status.
nlohmann::json status_json(const ServiceStatus& s, const Service& service);

}  // namespace skyprobe::daemon
