#include <charconv>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "http_dashboard.hpp"
#include "http_files.hpp"
#include "http_products.hpp"
#include "http_routes.hpp"
#include "http_support.hpp"
#include "http_views.hpp"
#include "skyprobe/base/percent_encoding.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {

using nlohmann::json;

namespace {

UtcTime parse_time_param(const std::string& name, const std::string& text) {
    if (text.size() > 40) throw ApiError{400, "bad_parameter", name + " is too long"};
    try {
        return parse_iso8601(text);
    } catch (const std::exception& e) {
        throw ApiError{400, "bad_parameter",
                       name + ": '" + text + "' is not an ISO-8601 time with a zone (" + e.what() + ")"};
    }
}

// RFC 3986's unreserved characters: the only ones a query value may carry as themselves.
bool unreserved_in_url(unsigned char c) { return std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~'; }

std::string url_encode(const std::string& text) { return percent_encode(text, unreserved_in_url); }

std::string download_base(const ProbeRow& row) {
    std::string name = row.exr_path.substr(row.exr_path.find_last_of('/') + 1);
    if (auto dot = name.rfind('.'); dot != std::string::npos) name.resize(dot);
    return "skyprobe-" + name;
}

// A page size in [1, kMaxPageLimit]; 400 bad_limit otherwise.
int parse_limit(const std::string& text) {
    int limit = 0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), limit);
    if (ec != std::errc{} || ptr != text.data() + text.size() || limit < 1 || limit > kMaxPageLimit) {
        throw ApiError{
            400, "bad_limit",
            "limit must be an integer in [1, " + std::to_string(kMaxPageLimit) + "], not '" + text.substr(0, 40) + "'"};
    }
    return limit;
}

// The catalog window a listing asks for (a local date, or from/to; limit; cursor), and the
// answer's "window" object naming the local day when one was asked for.
ProbeQuery probe_query(const httplib::Request& req, const Service& svc, json& window) {
    ProbeQuery q;
    if (req.has_param("date")) {
        if (req.has_param("from") || req.has_param("to")) {
            throw ApiError{400, "bad_parameter", "use either date or from/to, not both"};
        }
        const std::string text = req.get_param_value("date");
        std::chrono::year_month_day day;
        try {
            day = parse_date(text);
        } catch (const std::invalid_argument& e) {
            throw ApiError{400, "bad_date", e.what()};
        }
        const auto [begin, end] = svc.time_zone().local_day_utc(day);
        q.from = begin;
        q.to = end;
        window = {{"date", text}, {"time_zone", svc.time_zone().name()}};
    }
    if (req.has_param("from")) q.from = parse_time_param("from", req.get_param_value("from"));
    if (req.has_param("to")) q.to = parse_time_param("to", req.get_param_value("to"));
    if (q.from && q.to && *q.to < *q.from) throw ApiError{400, "bad_parameter", "to is before from"};
    if (req.has_param("limit")) q.limit = parse_limit(req.get_param_value("limit"));
    if (req.has_param("cursor")) q.cursor = req.get_param_value("cursor");
    return q;
}

void list_probes(Service& svc, const httplib::Request& req, httplib::Response& res) {
    check_params(req, {"date", "from", "to", "limit", "cursor"});
    json window;
    const ProbeQuery q = probe_query(req, svc, window);
    const ProbePage page = svc.catalog().list(q);
    json probes = json::array();
    for (const auto& p : page.probes) probes.push_back(probe_json(p, false));
    window["from"] = q.from ? json(format_iso8601_utc(*q.from)) : json(nullptr);
    window["to"] = q.to ? json(format_iso8601_utc(*q.to)) : json(nullptr);
    json body{{"probes", std::move(probes)},
              {"count", page.probes.size()},
              {"window", window},
              {"next_cursor", page.next_cursor ? json(*page.next_cursor) : json(nullptr)}};
    if (page.next_cursor) {
        std::string next =
            "/api/v1/probes?limit=" + std::to_string(q.limit) + "&cursor=" + url_encode(*page.next_cursor);
        if (req.has_param("date")) next += "&date=" + req.get_param_value("date");
        if (req.has_param("from")) next += "&from=" + url_encode(req.get_param_value("from"));
        if (req.has_param("to")) next += "&to=" + url_encode(req.get_param_value("to"));
        body["next"] = next;
    }
    send_json(res, 200, body);
}

// The catalog row of "latest" or of a numbered probe: 404 when there is none, 400 for a bad id.
ProbeRow probe_row(Service& svc, const std::string& name) {
    std::optional<ProbeRow> row;
    if (name == "latest") {
        row = svc.catalog().latest();
        if (!row) throw ApiError{404, "no_probes", "the archive has no probes yet"};
    } else {
        const std::int64_t id = parse_id(name);
        row = svc.catalog().by_id(id);
        if (!row) throw ApiError{404, "unknown_probe", "no probe with id " + std::to_string(id)};
    }
    return *std::move(row);
}

void get_probe(Service& svc, const std::shared_ptr<DownloadThrottle>& throttle, const httplib::Request& req,
               httplib::Response& res) {
    check_params(req, {"size"});
    std::string name = req.matches[1];
    std::string ext;
    // One extension at most: "1.jpg.exr" is no probe's name.
    for (const char* e : {".exr", ".jpg"}) {
        if (ext.empty() && name.size() > 4 && name.compare(name.size() - 4, 4, e) == 0) {
            ext = e;
            name.resize(name.size() - 4);
        }
    }
    ProbeRow row = probe_row(svc, name);
    if (req.has_param("size") && ext != ".jpg") {
        throw ApiError{400, "unknown_parameter", "size applies to the preview ({id}.jpg) only"};
    }
    if (ext.empty()) {
        if (name == "latest") {
            if (auto with_frames = svc.catalog().by_id(row.id)) row = *std::move(with_frames);
        }
        json body = probe_json(row, true);
        body["products"] = probe_products_json(svc.catalog(), row.id);
        send_json(res, 200, body);
        return;
    }
    if (row.status == ProbeStatus::missing) {
        throw ApiError{410, "file_missing", "probe " + std::to_string(row.id) + "'s file is missing from the archive"};
    }
    if (ext == ".exr") {
        serve_file(req, res, svc.archive(), row.exr_path, "image/x-exr", download_base(row) + ".exr",
                   row.exr_sha256.empty() ? "exr-" + std::to_string(row.id) : row.exr_sha256, name != "latest",
                   throttle);
    } else {
        if (row.jpeg_path.empty()) throw ApiError{404, "no_preview", "this probe has no JPEG preview"};
        if (req.has_param("size")) return serve_thumbnail(req, res, svc, row);
        serve_file(req, res, svc.archive(), row.jpeg_path, "image/jpeg", "",
                   "jpg-" + (row.exr_sha256.empty() ? std::to_string(row.id) : row.exr_sha256.substr(0, 32)),
                   name != "latest", throttle);
    }
}

}  // namespace

void install_probe_routes(httplib::Server& s, Service& svc, std::shared_ptr<DownloadThrottle> throttle) {
    s.Get("/api/v1/probes", guard_api_errors([&svc](const httplib::Request& req, httplib::Response& res) {
              list_probes(svc, req, res);
          }));
    s.Get(R"(/api/v1/probes/([^/]+))",
          guard_api_errors([&svc, throttle](const httplib::Request& req, httplib::Response& res) {
              get_probe(svc, throttle, req, res);
          }));
}

}  // namespace skyprobe::daemon
