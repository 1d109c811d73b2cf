// The products end to end: the daemon in-process on a clear simulated midday (600x clock), each
// probe's products in its EXR header, its catalog row and its JSON, and every products route over
// real HTTP on 127.0.0.1 (the day's series as JSON and CSV, its summary, the lat-long map read back
// with OpenImageIO, the sun light, illuminance on a plane) with its bad-parameter answers.
#include <httplib.h>

#include <cmath>
#include <sstream>

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/base/time_zone.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

constexpr int kProbes = 4;

class ProductsHttp : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        dir_ = new TempDir("products");
        DaemonConfig config = simulator_config(dir_->path / "data");
        config.camera.simulator.scene = "clear";
        config.clock.start = parse_iso8601("2026-06-21T10:00:00Z");  // the sun high over Zurich
        config.products.ground_albedo = 0.2;
        ServiceOptions options;
        options.config = config;
        service_ = new Service(std::move(options));
        service_->start();
        const bool captured = wait_for(
            [] {
                const auto rows = service_->catalog().all_probes();
                if (static_cast<int>(rows.size()) < kProbes) return false;
                for (const auto& r : rows)
                    if (!service_->catalog().products_of(r.id)) return false;
                return true;
            },
            90s, 50ms);
        ASSERT_TRUE(captured) << "no probes with products within 90 s";
        service_->pause();
        // A probe in flight lands; after that the catalog stays as it is.
        std::int64_t stable = -1;
        ASSERT_TRUE(wait_for(
            [&] {
                const auto n = service_->catalog().totals().probes;
                const bool writer_idle =
                    !service_->status().archive_queue.writing && service_->status().archive_queue.waiting == 0;
                const bool same = n == stable && writer_idle;
                stable = n;
                return same;
            },
            20s, 300ms));
    }
    static void TearDownTestSuite() {
        delete service_;
        service_ = nullptr;
        delete dir_;
        dir_ = nullptr;
    }
    static httplib::Client client() {
        httplib::Client c("127.0.0.1", service_->http_port());
        c.set_read_timeout(30, 0);
        return c;
    }
    static json get_json(const std::string& path) {
        auto r = client().Get(path);
        EXPECT_TRUE(r) << path;
        if (!r) return json();
        EXPECT_EQ(r->status, 200) << path << ": " << r->body;
        return json::parse(r->body, nullptr, false);
    }
    // The API's error shape, its status and code, and a message naming `names`.
    static void expect_error(const std::string& path, int status, const std::string& code, const std::string& names) {
        auto r = client().Get(path);
        ASSERT_TRUE(r) << path;
        EXPECT_EQ(r->status, status) << path << ": " << r->body;
        EXPECT_EQ(r->get_header_value("Content-Type"), "application/json") << path;
        const json j = json::parse(r->body, nullptr, false);
        ASSERT_TRUE(j.is_object()) << r->body;
        EXPECT_EQ(j["error"]["code"], code) << path << ": " << r->body;
        EXPECT_NE(j["error"]["message"].get<std::string>().find(names), std::string::npos) << path << ": " << r->body;
    }
    static std::string today() {
        const auto first = service_->catalog().all_probes().front();
        return format_date(service_->time_zone().local_date(first.capture_start));
    }
    static std::int64_t first_id() { return service_->catalog().all_probes().front().id; }

    static TempDir* dir_;
    static Service* service_;
};
TempDir* ProductsHttp::dir_ = nullptr;
Service* ProductsHttp::service_ = nullptr;

TEST_F(ProductsHttp, EveryProbeHasProductsInItsHeaderItsRowAndItsJson) {
    for (const auto& row : service_->catalog().all_probes()) {
        const auto record = service_->catalog().products_of(row.id);
        ASSERT_TRUE(record && record->products) << row.id << (record ? record->error : "");
        const SkyProducts& p = *record->products;
        ASSERT_TRUE(p.illuminance.ghi_lx.value);
        EXPECT_GT(*p.illuminance.ghi_lx.value, 10000.0);  // a clear June midday
        ASSERT_TRUE(p.sun.visible.value);
        EXPECT_TRUE(*p.sun.visible.value);
        EXPECT_NEAR(record->sun_apparent_elevation_deg, row.sun_elevation_deg, 0.2);

        const ProbeMetadata m = read_probe_metadata(service_->archive().absolute_path(row.exr_path));
        ASSERT_FALSE(m.products_json.empty());
        EXPECT_EQ(json::parse(m.products_json).get<SkyProducts>(), p);

        const json j = get_json("/api/v1/probes/" + std::to_string(row.id));
        EXPECT_EQ(j["products"].get<SkyProducts>(), p);
    }
}

TEST_F(ProductsHttp, ProductsRouteGivesTheCatalogsProductsAndGendaylitInputs) {
    const std::int64_t id = first_id();
    const json j = get_json("/api/v1/probes/" + std::to_string(id) + "/products");
    const SkyProducts p = *service_->catalog().products_of(id)->products;
    EXPECT_EQ(j["id"], id);
    EXPECT_EQ(j["products"].get<SkyProducts>(), p);
    ASSERT_TRUE(j["gendaylit"].is_object()) << j.dump();
    EXPECT_NEAR(j["gendaylit"]["direct_normal_lx"].get<double>(), *p.illuminance.dni_lx.value, 1e-6);
    EXPECT_NEAR(j["gendaylit"]["diffuse_horizontal_lx"].get<double>(), *p.illuminance.dhi_lx.value, 1e-6);
    EXPECT_EQ(j["gendaylit"]["command_line"].get<std::string>().rfind("gendaylit -ang ", 0), 0u);
}

TEST_F(ProductsHttp, DaysListsTheSitesLocalDatesWithCounts) {
    const json j = get_json("/api/v1/days");
    EXPECT_EQ(j["time_zone"], "Europe/Zurich");
    ASSERT_EQ(j["days"].size(), 1u) << j.dump();
    const json& d = j["days"][0];
    EXPECT_EQ(d["date"], today());
    EXPECT_EQ(d["probes"].get<std::int64_t>(), service_->catalog().totals().probes);
    EXPECT_EQ(d["with_products"].get<std::int64_t>(), service_->catalog().totals().probes);
    EXPECT_EQ(d["url"], "/api/v1/days/" + today());
}

TEST_F(ProductsHttp, DaySeriesHasOneRowPerProbeInJsonAndCsv) {
    const json j = get_json("/api/v1/days/" + today());
    const auto probes = service_->catalog().all_probes();
    ASSERT_EQ(j["probes"].size(), probes.size());
    EXPECT_EQ(j["count"], probes.size());
    EXPECT_EQ(j["time_zone"], "Europe/Zurich");

    auto r = client().Get("/api/v1/days/" + today() + "?format=csv");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200);
    EXPECT_EQ(r->get_header_value("Content-Type"), "text/csv; charset=utf-8");
    std::istringstream csv(r->body);
    std::string header;
    std::getline(csv, header);
    EXPECT_EQ(header,
              "id,time_utc,sun.ephemeris_elevation_deg,sun.ephemeris_azimuth_deg,illuminance.ghi_lx,"
              "illuminance.dhi_lx,illuminance.dni_lx,illuminance.vertical_lx.N,illuminance.vertical_lx.E,"
              "illuminance.vertical_lx.S,illuminance.vertical_lx.W,clouds.fraction,sun.visible,flags");
    std::string line;
    std::size_t rows = 0;
    while (std::getline(csv, line)) {
        ASSERT_LT(rows, probes.size());
        std::vector<std::string> cells;
        std::stringstream cells_in(line);
        for (std::string cell; std::getline(cells_in, cell, ',');) cells.push_back(cell);
        if (line.back() == ',') cells.emplace_back();  // an empty flags cell
        ASSERT_EQ(cells.size(), 14u) << line;
        const json& row = j["probes"][rows];
        EXPECT_EQ(std::stoll(cells[0]), row["id"].get<std::int64_t>());
        EXPECT_EQ(cells[1], row["time"].get<std::string>());
        EXPECT_DOUBLE_EQ(std::stod(cells[4]), row["illuminance"]["ghi_lx"]["value"].get<double>());
        EXPECT_DOUBLE_EQ(std::stod(cells[10]), row["illuminance"]["vertical_lx"]["W"]["value"].get<double>());
        EXPECT_EQ(cells[12], "true");
        ++rows;
    }
    EXPECT_EQ(rows, probes.size());
}

TEST_F(ProductsHttp, DaySeriesFormIsOneArrayPerColumnWithTheRowsFiguresToSixDigits) {
    const json rows = get_json("/api/v1/days/" + today())["probes"];
    const json j = get_json("/api/v1/days/" + today() + "?format=series");
    const auto probes = service_->catalog().all_probes();
    EXPECT_EQ(j["count"], probes.size());
    EXPECT_EQ(j["time_zone"], "Europe/Zurich");
    const json& c = j["columns"];
    for (const char* name : {"id", "time_utc", "sun.ephemeris_elevation_deg", "illuminance.ghi_lx", "illuminance.dhi_lx",
                             "illuminance.dni_lx", "clouds.fraction", "sun.visible", "frame_count"}) {
        ASSERT_TRUE(c.contains(name)) << name;
        ASSERT_EQ(c[name].size(), probes.size()) << name;
    }
    for (std::size_t i = 0; i < probes.size(); ++i) {
        EXPECT_EQ(c["id"][i].get<std::int64_t>(), probes[i].id);
        EXPECT_EQ(c["time_utc"][i], rows[i]["time"]);
        EXPECT_EQ(c["frame_count"][i].get<int>(), probes[i].frame_count);
        EXPECT_EQ(c["sun.visible"][i], rows[i]["sun"]["visible"]["value"]);
        for (const char* figure : {"ghi_lx", "dhi_lx", "dni_lx"}) {
            const double full = rows[i]["illuminance"][figure]["value"].get<double>();
            EXPECT_NEAR(c[std::string("illuminance.") + figure][i].get<double>(), full, 5e-6 * full) << figure;
        }
    }
    // The point of the form: a long day's chart costs a few dozen bytes per probe, not kilobytes.
    auto full = client().Get("/api/v1/days/" + today());
    auto series = client().Get("/api/v1/days/" + today() + "?format=series");
    ASSERT_TRUE(full && series);
    EXPECT_LT(series->body.size() * 5, full->body.size());
}

TEST_F(ProductsHttp, DaySummaryIntegratesTheSeries) {
    const json j = get_json("/api/v1/days/" + today());
    const json& rows = j["probes"];
    // Daylight exposure: the trapezoid of GHI over the probes' times (the catalog's, to the
    // nanosecond; the rows say them to the millisecond).
    const auto probes = service_->catalog().all_probes();
    ASSERT_EQ(probes.size(), rows.size());
    double lx_h = 0.0;
    for (std::size_t i = 1; i < rows.size(); ++i) {
        ASSERT_EQ(rows[i]["id"].get<std::int64_t>(), probes[i].id);
        const double dt_h = duration_to_seconds(probes[i].capture_start - probes[i - 1].capture_start) / 3600.0;
        lx_h += 0.5 *
                (rows[i]["illuminance"]["ghi_lx"]["value"].get<double>() +
                 rows[i - 1]["illuminance"]["ghi_lx"]["value"].get<double>()) *
                dt_h;
    }
    const json& s = j["summary"];
    EXPECT_EQ(s["probes"], rows.size());
    EXPECT_NEAR(s["daylight_exposure_lx_h"]["value"].get<double>(), lx_h, 1e-9 * lx_h);
    // A clear midday: the sun shines all the time the probes bridge.
    EXPECT_GT(s["bridged_s"].get<double>(), 0.0);
    EXPECT_NEAR(s["sunshine_duration_s"]["value"].get<double>(), s["bridged_s"].get<double>(), 1e-6);
    EXPECT_EQ(s["sunshine_rule"]["direct_normal_threshold_lx"].get<double>(), 12000.0);
    // Minutes of one morning span too little air mass for a Langley fit: it says so.
    EXPECT_TRUE(s["extinction"]["g"]["beta"]["value"].is_null());
    EXPECT_FALSE(s["extinction"]["g"]["beta"]["na"].get<std::string>().empty());
}

TEST_F(ProductsHttp, LatLongMapIsA2To1FloatExrInTheLatLongConvention) {
    const std::int64_t id = first_id();
    for (const char* sun : {"keep", "remove"}) {
        auto r = client().Get("/api/v1/probes/" + std::to_string(id) + "/latlong.exr?width=64&sun=" + sun);
        ASSERT_TRUE(r);
        ASSERT_EQ(r->status, 200) << r->body;
        EXPECT_EQ(r->get_header_value("Content-Type"), "image/x-exr");
        const fs::path file = dir_->path / (std::string("latlong-") + sun + ".exr");
        {
            std::ofstream out(file, std::ios::binary);
            out << r->body;
        }
        auto in = OIIO::ImageInput::open(file.string());
        ASSERT_TRUE(in) << OIIO::geterror();
        const OIIO::ImageSpec& spec = in->spec();
        EXPECT_EQ(spec.width, 64);
        EXPECT_EQ(spec.height, 32);
        EXPECT_GE(spec.nchannels, 3);
        EXPECT_EQ(spec.format, OIIO::TypeDesc::FLOAT);
        // OpenImageIO reads OpenEXR's envmap=latlong as this texture format.
        EXPECT_EQ(spec.get_string_attribute("textureformat"), "LatLong Environment");
        std::vector<float> pixels(static_cast<std::size_t>(spec.width * spec.height * spec.nchannels));
        ASSERT_TRUE(in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, pixels.data()));
        // The zenith row holds sky light; the nadir row the (black) ground.
        EXPECT_GT(pixels[1], 0.0f);
        EXPECT_EQ(pixels[static_cast<std::size_t>((spec.height - 1) * spec.width * spec.nchannels) + 1], 0.0f);
    }
}

TEST_F(ProductsHttp, SunJsonIsAUnitDirectionWithTheSunsLight) {
    const std::int64_t id = first_id();
    const json j = get_json("/api/v1/probes/" + std::to_string(id) + "/sun.json");
    const json& d = j["sun"]["direction"];
    ASSERT_EQ(d.size(), 3u) << j.dump();
    const double norm = std::hypot(d[0].get<double>(), d[1].get<double>(), d[2].get<double>());
    EXPECT_NEAR(norm, 1.0, 1e-9);
    EXPECT_GT(d[1].get<double>(), 0.5);  // +y is up: the sun high over Zurich
    EXPECT_GT(j["sun"]["illuminance_lx"].get<double>(), 10000.0);
}

TEST_F(ProductsHttp, IlluminanceOnAPlaneMatchesTheFacadesAndAddsTheGround) {
    const std::int64_t id = first_id();
    const SkyProducts p = *service_->catalog().products_of(id)->products;
    const std::string base = "/api/v1/probes/" + std::to_string(id) + "/illuminance";
    const json south = get_json(base + "?azimuth=180&tilt=90");
    const double ghi = *p.illuminance.ghi_lx.value;
    // The façade figure is the sky part; the configured albedo 0.2 adds 0.2 * GHI / 2 to a wall.
    EXPECT_NEAR(south["illuminance_lx"]["value"].get<double>(), *p.illuminance.vertical_lx.S.value + 0.1 * ghi,
                1e-3 * ghi);
    EXPECT_EQ(south["ground_albedo"].get<double>(), 0.2);
    const json up = get_json(base + "?azimuth=0&tilt=0");
    EXPECT_NEAR(up["illuminance_lx"]["value"].get<double>(), ghi, 1e-3 * ghi);
}

TEST_F(ProductsHttp, BadParametersGetA400NamingTheParameter) {
    const std::string probe = "/api/v1/probes/" + std::to_string(first_id());
    expect_error(probe + "/illuminance?tilt=90", 400, "missing_parameter", "azimuth");
    expect_error(probe + "/illuminance?azimuth=180", 400, "missing_parameter", "tilt");
    expect_error(probe + "/illuminance?azimuth=south&tilt=90", 400, "bad_parameter", "azimuth");
    expect_error(probe + "/illuminance?azimuth=180&tilt=200", 400, "bad_parameter", "tilt");
    expect_error(probe + "/illuminance?azimuth=nan&tilt=90", 400, "bad_parameter", "azimuth");
    expect_error(probe + "/illuminance?azimuth=1&tilt=2&albedo=3", 400, "unknown_parameter", "albedo");
    expect_error(probe + "/latlong.exr?width=7", 400, "bad_parameter", "width");
    expect_error(probe + "/latlong.exr?width=100000", 400, "bad_parameter", "width");
    expect_error(probe + "/latlong.exr?width=12px", 400, "bad_parameter", "width");
    expect_error(probe + "/latlong.exr?sun=hide", 400, "bad_parameter", "sun");
    expect_error(probe + "/products?x=1", 400, "unknown_parameter", "x");
    expect_error(probe + "/sun.json?width=3", 400, "unknown_parameter", "width");
    expect_error("/api/v1/probes/abc/products", 400, "bad_id", "abc");
    expect_error("/api/v1/probes/987654/products", 404, "unknown_probe", "987654");
    expect_error("/api/v1/probes/987654/latlong.exr", 404, "unknown_probe", "987654");
    expect_error("/api/v1/days/" + today() + "?format=xml", 400, "bad_parameter", "format");
    expect_error("/api/v1/days/2026-13-01", 400, "bad_date", "date");
    expect_error("/api/v1/days/yesterday", 400, "bad_date", "date");
    expect_error("/api/v1/days?date=2026-06-21", 400, "unknown_parameter", "date");
}

TEST_F(ProductsHttp, ADayWithoutProbesIsAnEmptySeries) {
    const json j = get_json("/api/v1/days/2020-01-01");
    EXPECT_EQ(j["count"], 0);
    EXPECT_TRUE(j["probes"].empty());
    EXPECT_TRUE(j["summary"]["daylight_exposure_lx_h"]["value"].is_null());
    auto r = client().Get("/api/v1/days/2020-01-01?format=csv");
    ASSERT_TRUE(r);
    EXPECT_EQ(std::count(r->body.begin(), r->body.end(), '\n'), 1);  // the header alone
    const json series = get_json("/api/v1/days/2020-01-01?format=series");
    EXPECT_EQ(series["count"], 0);
    EXPECT_TRUE(series["columns"]["time_utc"].empty());
}

}  // namespace
}  // namespace skyprobe::daemon
