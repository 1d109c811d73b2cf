// The HTTP API's parts shared by its route files (http_api.cpp, http_dashboard.cpp): the JSON
// error answer, parameter checks, and the dashboard's routes. Internal to skyprobed.
#pragma once

#include <functional>
#include <set>
#include <string>

#include <httplib.h>
#include <nlohmann/json.hpp>

namespace skyprobe {
struct ProbeRow;
}

namespace skyprobe::daemon {

class Service;

// A client error with its HTTP status and a stable machine-readable code.
struct ApiError {
    int status;
    std::string code;
    std::string message;
};

void send_json(httplib::Response& res, int status, const nlohmann::json& body);
void send_error(httplib::Response& res, const ApiError& e);
// Refuses (ApiError 400) a parameter not in `allowed`, or one longer than the API's bound.
void check_params(const httplib::Request& req, const std::set<std::string>& allowed);

// Wraps a handler so every ApiError and exception becomes a JSON error with its status.
using Guard = std::function<httplib::Server::Handler(httplib::Server::Handler)>;

// GET / and /ui/* (the embedded web/ files), GET /api/v1/days, /api/v1/days/{date}/sky-strip.jpg
// and /api/v1/probes/{id}/view.
void install_dashboard_routes(httplib::Server& server, Service& service, const Guard& guarded);
// GET /api/v1/probes/{id}.jpg?size=thumb: the preview scaled down, cached.
void serve_thumbnail(const httplib::Request& req, httplib::Response& res, Service& service, const ProbeRow& row);

}  // namespace skyprobe::daemon
