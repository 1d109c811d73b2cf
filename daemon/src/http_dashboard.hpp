// The dashboard's routes: the page (web/, embedded at build time) and the documented endpoints
// only it needed: a day's sky strip, a probe's view, thumbnails. Internal to the daemon's HTTP API.
#pragma once

#include <httplib.h>

namespace skyprobe {
struct ProbeRow;
}

namespace skyprobe::daemon {

class Service;

// GET / and /ui/*, GET /api/v1/days/{date}/sky-strip.jpg and /api/v1/probes/{id}/view.
void install_dashboard_routes(httplib::Server& server, Service& service);
// GET /api/v1/probes/{id}.jpg?size=thumb: the preview scaled down, cached.
void serve_thumbnail(const httplib::Request& req, httplib::Response& res, Service& service, const ProbeRow& row);

}  // namespace skyprobe::daemon
