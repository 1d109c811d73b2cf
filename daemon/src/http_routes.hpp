// The HTTP API's route groups, each installed on the server by HttpApi. Internal to the daemon.
#pragma once

#include <memory>

#include <httplib.h>

namespace skyprobe::daemon {

class DownloadThrottle;
class Service;

// GET /healthz, /metrics and /api/v1/status.
void install_status_routes(httplib::Server& server, Service& service);
// GET /api/v1/probes (a window of the catalog, paged) and /api/v1/probes/{id|latest}[.exr|.jpg].
void install_probe_routes(httplib::Server& server, Service& service, std::shared_ptr<DownloadThrottle> throttle);
// POST /api/v1/capture, /pause and /resume, behind the configured bearer token.
void install_control_routes(httplib::Server& server, Service& service);

}  // namespace skyprobe::daemon
