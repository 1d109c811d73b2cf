#include "http_products.hpp"

#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "http_support.hpp"
#include "skyprobe/daemon/day_summary.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/latlong.hpp"

namespace skyprobe::daemon {

using nlohmann::json;

namespace {

// Local days are unions of quarter hours in every time zone in use.
constexpr Duration kDayBucket = std::chrono::minutes(15);
constexpr int kMinLatLongWidthPx = 8;
constexpr int kMaxLatLongWidthPx = 8192;
constexpr int kDefaultLatLongWidthPx = 1024;

// A finite decimal number, the whole text; 400 bad_parameter naming `name` otherwise.
double parse_number(const std::string& name, const std::string& text, double lo, double hi, const char* unit) {
    double v = 0.0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (text.empty() || ec != std::errc{} || ptr != text.data() + text.size() || !std::isfinite(v)) {
        throw ApiError{400, "bad_parameter", name + ": '" + text.substr(0, 40) + "' is not a number"};
    }
    if (v < lo || v > hi) {
        std::ostringstream m;
        m << name << ": " << text.substr(0, 40) << " is outside [" << lo << ", " << hi << "]" << unit;
        throw ApiError{400, "bad_parameter", m.str()};
    }
    return v;
}

const std::string& required_param(const httplib::Request& req, const std::string& name) {
    const auto it = req.params.find(name);
    if (it == req.params.end()) throw ApiError{400, "missing_parameter", name + " is required"};
    return it->second;
}

// Every probe has the products' figures in its row; the summary and series read the catalog only.
std::vector<ProductsSeriesRow> day_rows(Service& svc, std::chrono::year_month_day day) {
    const auto [begin, end] = svc.time_zone().local_day_utc(day);
    return svc.catalog().products_series(begin, end);
}

json days_json(Service& svc) {
    std::map<std::string, std::pair<std::int64_t, std::int64_t>> days;  // date -> probes, with products
    for (const BucketCount& b : svc.catalog().counts_per_bucket(kDayBucket)) {
        auto& d = days[format_date(svc.time_zone().local_date(b.start))];
        d.first += b.probes;
        d.second += b.with_products;
    }
    json list = json::array();
    for (const auto& [date, counts] : days) {
        list.push_back({{"date", date},
                        {"probes", counts.first},
                        {"with_products", counts.second},
                        {"url", "/api/v1/days/" + date}});
    }
    return {{"time_zone", svc.time_zone().name()}, {"days", std::move(list)}};
}

// The figures a day's row lists; lower bounds are named among its flags.
std::vector<std::string> row_flags(const ProductsSeriesRow& r) {
    std::vector<std::string> flags = r.flags;
    const IlluminanceProducts& i = r.products.illuminance;
    const std::pair<const char*, const MeasuredValue*> figures[] = {{"illuminance.ghi_lx", &i.ghi_lx},
                                                                    {"illuminance.dhi_lx", &i.dhi_lx},
                                                                    {"illuminance.dni_lx", &i.dni_lx},
                                                                    {"illuminance.vertical_lx.N", &i.vertical_lx.N},
                                                                    {"illuminance.vertical_lx.E", &i.vertical_lx.E},
                                                                    {"illuminance.vertical_lx.S", &i.vertical_lx.S},
                                                                    {"illuminance.vertical_lx.W", &i.vertical_lx.W},
                                                                    {"clouds.fraction", &r.products.clouds.fraction}};
    for (const auto& [name, m] : figures)
        if (m->value && m->lower_bound) flags.push_back(std::string("lower_bound:") + name);
    return flags;
}

json row_json(const ProductsSeriesRow& r) {
    const SkyProducts& p = r.products;
    return {{"id", r.probe_id},
            {"time", format_iso8601_utc(r.capture_start)},
            {"url", "/api/v1/probes/" + std::to_string(r.probe_id)},
            {"sun",
             {{"ephemeris_elevation_deg", p.sun.ephemeris_elevation_deg},
              {"ephemeris_azimuth_deg", p.sun.ephemeris_azimuth_deg},
              {"visible", p.sun.visible}}},
            {"illuminance",
             {{"ghi_lx", p.illuminance.ghi_lx},
              {"dhi_lx", p.illuminance.dhi_lx},
              {"dni_lx", p.illuminance.dni_lx},
              {"vertical_lx", p.illuminance.vertical_lx}}},
            {"clouds", p.clouds},
            {"flags", row_flags(r)}};
}

DaySummaryOptions summary_options(const ProductsConfig& c) {
    DaySummaryOptions o;
    o.sunshine_threshold_lx = c.sunshine_threshold_lx;
    o.max_gap_s = c.max_gap_s;
    return o;
}

void append_number(std::string& out, double v) {
    char buf[32];
    const auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, v);
    if (ec == std::errc{}) out.append(buf, ptr);
}

void append_measured(std::string& out, const MeasuredValue& m) {
    out += ',';
    if (m.value) append_number(out, *m.value);
}

// Probe geometries are costly at full size: the routes that read pixels share the last one built,
// and take turns (they are CPU-bound, and the HTTP threads run below the capture loop).
class GeometryShare {
public:
    template <class Fn>
    auto with(Service& svc, const Probe& probe, Fn fn) {
        const auto calibration = svc.calibration();
        if (!calibration) throw ApiError{503, "no_calibration", "the camera is not set up yet: no calibration"};
        if (probe.metadata.calibration_id != calibration->id) {
            throw ApiError{409, "calibration_mismatch",
                           "the probe was taken with calibration '" + probe.metadata.calibration_id +
                               "', the daemon has '" + calibration->id + "'"};
        }
        std::lock_guard lock(mutex_);
        return fn(cache_.get(probe, *calibration));
    }

private:
    std::mutex mutex_;
    ProbeGeometryCache cache_;
};

Probe read_archived_probe(Service& svc, const ProbeRow& row) {
    try {
        return read_probe_exr(svc.archive().absolute_path(row.exr_path));
    } catch (const std::exception& e) {
        throw ApiError{500, "probe_unreadable",
                       "probe " + std::to_string(row.id) + "'s file cannot be read: " + std::string(e.what())};
    }
}

// A file written for one answer, removed when the answer has it.
struct ScratchFile {
    std::filesystem::path path;
    ~ScratchFile() {
        std::error_code ec;
        std::filesystem::remove(path, ec);
    }
};

std::string latlong_bytes(const LatLongMap& map, const Probe& probe, std::int64_t id) {
    const auto tid = std::hash<std::thread::id>{}(std::this_thread::get_id());
    ScratchFile file{std::filesystem::temp_directory_path() /
                     ("skyprobe-latlong-" + std::to_string(::getpid()) + "-" + std::to_string(id) + "-" +
                      std::to_string(tid) + ".exr")};
    write_latlong_exr(map, probe, file.path);
    std::ifstream in(file.path, std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    if (!in.good() && !in.eof()) throw std::runtime_error("reading back the lat-long map failed");
    return bytes.str();
}

int parse_width(const httplib::Request& req) {
    if (!req.has_param("width")) return kDefaultLatLongWidthPx;
    const std::string text = req.get_param_value("width");
    int w = 0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), w);
    if (text.empty() || ec != std::errc{} || ptr != text.data() + text.size() || w < kMinLatLongWidthPx ||
        w > kMaxLatLongWidthPx || w % 2 != 0) {
        throw ApiError{400, "bad_parameter",
                       "width: '" + text.substr(0, 40) + "' is not an even integer in [" +
                           std::to_string(kMinLatLongWidthPx) + ", " + std::to_string(kMaxLatLongWidthPx) + "]"};
    }
    return w;
}

SunInMap parse_sun(const httplib::Request& req) {
    if (!req.has_param("sun")) return SunInMap::keep;
    try {
        return sun_in_map_from_name(req.get_param_value("sun"));
    } catch (const std::invalid_argument& e) {
        throw ApiError{400, "bad_parameter", std::string("sun: ") + e.what()};
    }
}

}  // namespace

json probe_products_json(const Catalog& catalog, std::int64_t probe_id) {
    const auto record = catalog.products_of(probe_id);
    if (!record) return nullptr;
    if (!record->products) return {{"error", record->error}, {"computed_at", format_iso8601_utc(record->computed_at)}};
    return *record->products;
}

std::string day_series_csv(const std::vector<ProductsSeriesRow>& rows) {
    std::string out =
        "id,time_utc,sun.ephemeris_elevation_deg,sun.ephemeris_azimuth_deg,illuminance.ghi_lx,illuminance.dhi_lx,"
        "illuminance.dni_lx,illuminance.vertical_lx.N,illuminance.vertical_lx.E,illuminance.vertical_lx.S,"
        "illuminance.vertical_lx.W,clouds.fraction,sun.visible,flags\n";
    out.reserve(out.size() + rows.size() * 200);
    for (const ProductsSeriesRow& r : rows) {
        const SkyProducts& p = r.products;
        out += std::to_string(r.probe_id);
        out += ',';
        out += format_iso8601_utc(r.capture_start);
        out += ',';
        append_number(out, p.sun.ephemeris_elevation_deg);
        out += ',';
        append_number(out, p.sun.ephemeris_azimuth_deg);
        const IlluminanceProducts& i = p.illuminance;
        for (const MeasuredValue* m : {&i.ghi_lx, &i.dhi_lx, &i.dni_lx, &i.vertical_lx.N, &i.vertical_lx.E,
                                       &i.vertical_lx.S, &i.vertical_lx.W, &p.clouds.fraction})
            append_measured(out, *m);
        out += ',';
        if (p.sun.visible.value) out += *p.sun.visible.value ? "true" : "false";
        out += ',';
        // Flags are identifiers: ';' keeps them in one cell without quoting.
        bool first = true;
        for (const auto& f : row_flags(r)) {
            if (!first) out += ';';
            out += f;
            first = false;
        }
        out += '\n';
    }
    return out;
}

namespace {

// Six significant digits: a chart's resolution many times over, and a third of the bytes.
double series_value(double v) {
    char buf[32];
    const auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 6);
    return ec == std::errc{} ? std::strtod(std::string(buf, ptr).c_str(), nullptr) : v;
}

json series_value(const MeasuredValue& m) { return m.value ? json(series_value(*m.value)) : json(nullptr); }

}  // namespace

json day_series_columns(const std::vector<ProductsSeriesRow>& rows) {
    json id = json::array(), time = json::array(), elevation = json::array(), ghi = json::array(), dhi = json::array(),
         dni = json::array(), clouds = json::array(), visible = json::array(), frames = json::array();
    for (const ProductsSeriesRow& r : rows) {
        const SkyProducts& p = r.products;
        id.push_back(r.probe_id);
        time.push_back(format_iso8601_utc(r.capture_start));
        elevation.push_back(series_value(p.sun.ephemeris_elevation_deg));
        ghi.push_back(series_value(p.illuminance.ghi_lx));
        dhi.push_back(series_value(p.illuminance.dhi_lx));
        dni.push_back(series_value(p.illuminance.dni_lx));
        clouds.push_back(series_value(p.clouds.fraction));
        visible.push_back(p.sun.visible.value ? json(*p.sun.visible.value) : json(nullptr));
        frames.push_back(r.frame_count);
    }
    return {{"id", std::move(id)},
            {"time_utc", std::move(time)},
            {"sun.ephemeris_elevation_deg", std::move(elevation)},
            {"illuminance.ghi_lx", std::move(ghi)},
            {"illuminance.dhi_lx", std::move(dhi)},
            {"illuminance.dni_lx", std::move(dni)},
            {"clouds.fraction", std::move(clouds)},
            {"sun.visible", std::move(visible)},
            {"frame_count", std::move(frames)}};
}

void install_product_routes(httplib::Server& s, Service& svc) {
    const auto geometry = std::make_shared<GeometryShare>();

    s.Get("/api/v1/days", guard_api_errors([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              send_json(res, 200, days_json(svc));
          }));
    s.Get(R"(/api/v1/days/([^/]+))", guard_api_errors([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {"format"});
              const std::string format = req.has_param("format") ? req.get_param_value("format") : "json";
              if (format != "json" && format != "csv" && format != "series")
                  throw ApiError{400, "bad_parameter",
                                 "format: '" + format.substr(0, 40) + "' is not json, csv or series"};
              const std::string date = req.matches[1];
              const auto day = parse_date_param(date);
              const auto rows = day_rows(svc, day);
              if (format == "csv") {
                  res.set_header("Content-Disposition", "attachment; filename=\"skyprobe-" + date + ".csv\"");
                  res.set_content(day_series_csv(rows), "text/csv; charset=utf-8");
                  return;
              }
              const auto [begin, end] = svc.time_zone().local_day_utc(day);
              json body = {{"date", date},
                           {"time_zone", svc.time_zone().name()},
                           {"from", format_iso8601_utc(begin)},
                           {"to", format_iso8601_utc(end)},
                           {"count", rows.size()}};
              if (format == "series") {
                  body["columns"] = day_series_columns(rows);
              } else {
                  json list = json::array();
                  for (const auto& r : rows) list.push_back(row_json(r));
                  body["probes"] = std::move(list);
                  body["summary"] = summarise_day(rows, summary_options(svc.config().products));
                  body["csv"] = "/api/v1/days/" + date + "?format=csv";
              }
              send_json(res, 200, body);
          }));
    s.Get(
        R"(/api/v1/probes/([^/]+)/products)",
        guard_api_errors([&svc](const httplib::Request& req, httplib::Response& res) {
            check_params(req, {});
            const std::int64_t id = parse_id(req.matches[1]);
            if (!svc.catalog().by_id(id))
                throw ApiError{404, "unknown_probe", "no probe with id " + std::to_string(id)};
            const auto record = svc.catalog().products_of(id);
            if (!record)
                throw ApiError{404, "no_products", "probe " + std::to_string(id) + "'s products are not computed yet"};
            if (!record->products)
                throw ApiError{404, "products_failed",
                               "probe " + std::to_string(id) + "'s products could not be computed: " + record->error};
            const auto gendaylit = gendaylit_inputs(*record->products);
            json gendaylit_json = nullptr;
            if (gendaylit) {
                gendaylit_json = *gendaylit;
                gendaylit_json["command_line"] = gendaylit->command_line();
            }
            send_json(res, 200,
                      {{"id", id},
                       {"computed_at", format_iso8601_utc(record->computed_at)},
                       {"products", *record->products},
                       {"gendaylit", gendaylit_json}});
        }));
    s.Get(R"(/api/v1/probes/([^/]+)/latlong\.exr)",
          guard_api_errors([&svc, geometry](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {"width", "sun"});
              LatLongOptions options;
              options.width_px = parse_width(req);
              options.sun = parse_sun(req);
              const ProbeRow row = archived_row(svc, req.matches[1]);
              const Probe probe = read_archived_probe(svc, row);
              const LatLongMap map =
                  geometry->with(svc, probe, [&](const ProbeGeometry& g) { return make_latlong(probe, g, options); });
              res.set_header("Content-Disposition",
                             "attachment; filename=\"skyprobe-" + std::to_string(row.id) + "-latlong.exr\"");
              res.set_content(latlong_bytes(map, probe, row.id), "image/x-exr");
          }));
    s.Get(R"(/api/v1/probes/([^/]+)/sun\.json)",
          guard_api_errors([&svc, geometry](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const ProbeRow row = archived_row(svc, req.matches[1]);
              const Probe probe = read_archived_probe(svc, row);
              const auto light =
                  geometry->with(svc, probe, [&](const ProbeGeometry& g) { return measure_sun_light(probe, g); });
              if (!light)
                  throw ApiError{404, "no_sun",
                                 "probe " + std::to_string(row.id) +
                                     " has no sun light: the sun is below the horizon or unmeasured"};
              send_json(res, 200,
                        {{"id", row.id}, {"frame", "OpenEXR latlong: +x east, +y up, +z south"}, {"sun", *light}});
          }));
    s.Get(R"(/api/v1/probes/([^/]+)/illuminance)",
          guard_api_errors([&svc, geometry](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {"azimuth", "tilt"});
              PlaneOrientation plane;
              plane.azimuth_deg = parse_number("azimuth", required_param(req, "azimuth"), -360.0, 360.0, "°");
              plane.tilt_deg = parse_number("tilt", required_param(req, "tilt"), 0.0, 180.0, "°");
              const ProbeRow row = archived_row(svc, req.matches[1]);
              const Probe probe = read_archived_probe(svc, row);
              const auto albedo = svc.config().products.ground_albedo;
              const MeasuredValue e = geometry->with(
                  svc, probe, [&](const ProbeGeometry& g) { return plane_illuminance(probe, g, plane, albedo); });
              send_json(res, 200,
                        {{"id", row.id},
                         {"plane", {{"azimuth_deg", plane.azimuth_deg}, {"tilt_deg", plane.tilt_deg}}},
                         {"ground_albedo", albedo ? json(*albedo) : json(nullptr)},
                         {"illuminance_lx", e}});
          }));
}

}  // namespace skyprobe::daemon
