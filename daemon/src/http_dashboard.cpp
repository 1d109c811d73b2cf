#include "http_dashboard.hpp"

#include <chrono>

#include "http_support.hpp"

#include "skyprobe/daemon/service.hpp"
#include "skyprobe/daemon/web_assets.hpp"

namespace skyprobe::daemon {

using nlohmann::json;

namespace {

// Revalidated on every load (no-cache): a new build's page is seen at once, an unchanged one
// costs a 304.
void serve_asset(const httplib::Request& req, httplib::Response& res, const WebAsset& asset) {
    res.set_header("ETag", std::string(asset.etag));
    res.set_header("Cache-Control", "no-cache");
    res.set_header("X-Content-Type-Options", "nosniff");
    if (req.get_header_value("If-None-Match") == asset.etag) {
        res.status = 304;
        return;
    }
    res.set_content(asset.content.data(), asset.content.size(), std::string(asset.content_type));
}

const WebAsset* find_asset(std::string_view name) {
    for (const auto& a : web_assets())
        if (a.name == name) return &a;
    return nullptr;
}

std::vector<ProbeRow> probes_of_day(Service& svc, std::chrono::year_month_day day) {
    const auto [begin, end] = svc.time_zone().local_day_utc(day);
    ProbeQuery q;
    q.from = begin;
    q.to = end;
    q.limit = kMaxPageLimit;
    std::vector<ProbeRow> rows;
    // A day at the shortest interval (1 s) has 86400 probes: 87 pages at most.
    for (int page = 0; page < 100; ++page) {
        ProbePage p = svc.catalog().list(q);
        rows.insert(rows.end(), std::make_move_iterator(p.probes.begin()), std::make_move_iterator(p.probes.end()));
        if (!p.next_cursor) break;
        q.cursor = p.next_cursor;
    }
    return rows;
}

void send_jpeg(const httplib::Request& req, httplib::Response& res, const std::string& etag, std::string bytes,
               const char* cache_control) {
    res.set_header("ETag", etag);
    res.set_header("Cache-Control", cache_control);
    if (req.get_header_value("If-None-Match") == etag) {
        res.status = 304;
        return;
    }
    res.set_content(std::move(bytes), "image/jpeg");
}

}  // namespace

void serve_thumbnail(const httplib::Request& req, httplib::Response& res, Service& svc, const ProbeRow& row) {
    if (req.get_param_value("size") != "thumb")
        throw ApiError{400, "bad_size", "size must be 'thumb' (" + std::to_string(kThumbnailWidthPx) + " px wide)"};
    const std::string etag =
        "\"thumb-" + (row.exr_sha256.empty() ? std::to_string(row.id) : row.exr_sha256.substr(0, 32)) + "\"";
    // A probe's preview never changes: browsers keep its thumbnail for a day without asking.
    send_jpeg(req, res, etag, svc.views().thumbnail(svc.archive(), row), "public, max-age=86400");
}

void install_dashboard_routes(httplib::Server& s, Service& svc) {
    s.Get("/", guard_api_errors([](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              serve_asset(req, res, *find_asset("index.html"));
          }));
    s.Get(R"(/ui/([A-Za-z0-9_.-]+))", guard_api_errors([](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const WebAsset* asset = find_asset(std::string(req.matches[1]));
              if (!asset) throw ApiError{404, "not_found", "no such dashboard file"};
              serve_asset(req, res, *asset);
          }));
    s.Get(R"(/api/v1/days/([^/]+)/sky-strip\.jpg)",
          guard_api_errors([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const std::string date = req.matches[1];
              const auto rows = probes_of_day(svc, parse_date_param(date));
              if (rows.empty()) throw ApiError{404, "no_probes", "no probes on " + date};
              // The day's strip changes when a probe is added: its last id and count name it.
              const std::string etag =
                  "\"strip-" + std::to_string(rows.size()) + "-" + std::to_string(rows.back().id) + "\"";
              if (req.get_header_value("If-None-Match") == etag) {
                  res.set_header("ETag", etag);
                  res.status = 304;
                  return;
              }
              const auto jpeg = svc.views().sky_strip(svc.archive(), rows);
              send_jpeg(req, res, etag, std::string(jpeg.begin(), jpeg.end()), "no-cache");
          }));
    s.Get(R"(/api/v1/probes/([^/.]+)/view)",
          guard_api_errors([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const auto row = archived_row(svc, req.matches[1]);
              send_json(res, 200, svc.views().view(svc.archive(), row).json);
          }));
}

}  // namespace skyprobe::daemon
