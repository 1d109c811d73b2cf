// What every HTTP route shares: the API's error (a status, a stable code, a message) and its JSON
// shape, the strict query-parameter check, the probe id, and the wrapper that turns whatever a
// handler throws into that error. Internal to the daemon's HTTP API.
#pragma once

#include <chrono>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {

// A client error with its HTTP status and a stable machine-readable code.
struct ApiError {
    int status;
    std::string code;
    std::string message;
};

// Strings in a body may carry a client's bytes (a path, a parameter value) that are not valid
// UTF-8; they are sent with U+FFFD in their place, so serialising an answer never throws.
void send_json(httplib::Response& res, int status, const nlohmann::json& body);
// {"error": {"code": ..., "message": ...}} with the error's status.
void send_error(httplib::Response& res, const ApiError& e);

// Refuses (400) a parameter not in `allowed`, one longer than kMaxParamBytes, or one given twice.
inline constexpr std::size_t kMaxParamBytes = 256;
void check_params(const httplib::Request& req, const std::set<std::string>& allowed);
// A positive decimal probe id; 400 bad_id otherwise.
std::int64_t parse_id(const std::string& text);
class Service;
// The probe's catalog row when its file is in the archive: 400 bad_id, 404 unknown_probe, 410
// file_missing otherwise.
ProbeRow archived_row(Service& svc, const std::string& id_text);
// A local date YYYY-MM-DD; 400 bad_date otherwise.
std::chrono::year_month_day parse_date_param(const std::string& text);

// Wraps a handler so every ApiError and exception becomes a JSON error with its status.
template <class Handler>
auto guard_api_errors(Handler handler) {
    return [handler = std::move(handler)](const httplib::Request& req, httplib::Response& res) {
        try {
            handler(req, res);
        } catch (const ApiError& e) {
            send_error(res, e);
        } catch (const CursorError& e) {
            send_error(res, {400, "bad_cursor", e.what()});
        } catch (const std::invalid_argument& e) {
            send_error(res, {400, "bad_request", e.what()});
        } catch (const std::exception& e) {
            spdlog::error("event=http_error path={} reason=\"{}\"", req.path, e.what());
            send_error(res, {500, "internal", "internal error; see the daemon log"});
        }
    };
}

}  // namespace skyprobe::daemon
