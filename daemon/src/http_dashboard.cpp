// The dashboard's routes: the page itself (web/, embedded at build time) and the documented
// /api/v1 endpoints only it needed: days with their probe counts, a day's sky strip, a probe's view.
#include "http_dashboard.hpp"

#include <charconv>
#include <chrono>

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

std::chrono::year_month_day day_param(const std::string& text) {
    try {
        return parse_date(text);
    } catch (const std::invalid_argument& e) {
        throw ApiError{400, "bad_date", e.what()};
    }
}

// "YYYY-MM" to its first day.
std::chrono::year_month_day month_param(const std::string& text) {
    int y = 0;
    unsigned m = 0;
    const bool shaped = text.size() == 7 && text[4] == '-' &&
                        std::from_chars(text.data(), text.data() + 4, y).ptr == text.data() + 4 &&
                        std::from_chars(text.data() + 5, text.data() + 7, m).ptr == text.data() + 7;
    const std::chrono::year_month_day first{std::chrono::year{y}, std::chrono::month{m}, std::chrono::day{1}};
    if (!shaped || !first.ok()) throw ApiError{400, "bad_month", "month must be YYYY-MM, not '" + text.substr(0, 20) + "'"};
    return first;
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

std::optional<ProbeRow> probe_param(Service& svc, const std::string& text) {
    std::int64_t id = 0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), id);
    if (ec != std::errc{} || ptr != text.data() + text.size() || id <= 0)
        throw ApiError{400, "bad_id", "probe id '" + text.substr(0, 40) + "' is not a positive integer"};
    auto row = svc.catalog().by_id(id);
    if (!row) throw ApiError{404, "unknown_probe", "no probe with id " + std::to_string(id)};
    if (row->status == ProbeStatus::missing)
        throw ApiError{410, "file_missing", "probe " + std::to_string(id) + "'s file is missing from the archive"};
    return row;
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
    const std::string etag = "\"thumb-" + (row.exr_sha256.empty() ? std::to_string(row.id) : row.exr_sha256.substr(0, 32)) + "\"";
    // A probe's preview never changes: browsers keep its thumbnail for a day without asking.
    send_jpeg(req, res, etag, svc.views().thumbnail(svc.archive(), row), "public, max-age=86400");
}

void install_dashboard_routes(httplib::Server& s, Service& svc, const Guard& guarded) {
    s.Get("/", guarded([](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              serve_asset(req, res, *find_asset("index.html"));
          }));
    s.Get(R"(/ui/([A-Za-z0-9_.-]+))", guarded([](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const WebAsset* asset = find_asset(std::string(req.matches[1]));
              if (!asset) throw ApiError{404, "not_found", "no such dashboard file"};
              serve_asset(req, res, *asset);
          }));
    s.Get("/api/v1/days", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {"month"});
              if (!req.has_param("month")) throw ApiError{400, "missing_parameter", "month=YYYY-MM is required"};
              const auto first = month_param(req.get_param_value("month"));
              json days = json::array();
              for (auto d = first; d.month() == first.month(); d = std::chrono::sys_days(d) + std::chrono::days(1)) {
                  const auto [begin, end] = svc.time_zone().local_day_utc(d);
                  const std::int64_t n = svc.catalog().count(begin, end);
                  if (n == 0) continue;
                  char date[16];
                  std::snprintf(date, sizeof date, "%04d-%02u-%02u", static_cast<int>(d.year()),
                                static_cast<unsigned>(d.month()), static_cast<unsigned>(d.day()));
                  days.push_back({{"date", date}, {"probes", n}});
              }
              send_json(res, 200,
                        {{"month", req.get_param_value("month")},
                         {"time_zone", svc.time_zone().name()},
                         {"days", std::move(days)}});
          }));
    s.Get(R"(/api/v1/days/([^/]+)/sky-strip\.jpg)", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const std::string date = req.matches[1];
              const auto rows = probes_of_day(svc, day_param(date));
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
    s.Get(R"(/api/v1/probes/([^/.]+)/view)", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const auto row = probe_param(svc, req.matches[1]);
              send_json(res, 200, svc.views().view(svc.archive(), *row).json);
          }));
}

}  // namespace skyprobe::daemon
