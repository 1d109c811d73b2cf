// The daemon in-process on the simulator with a 600x clock, exercised over real HTTP on
// 127.0.0.1: capture across a sunrise, status, the day's list against the catalog, downloads
// (EXR read back with OpenImageIO, ETag, Range), control with a bearer token, bad requests.
#include <httplib.h>

#include <algorithm>
#include <iterator>

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/base/time_zone.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

constexpr const char* kToken = "s3cret-token-for-the-tests";
constexpr int kHttpNice = 7;

// The nice value of each of this process's threads (Linux: nice is per thread), from
// /proc/self/task/TID/stat field 19 (counted after the parenthesised command name).
std::vector<int> thread_nice_values() {
    std::vector<int> values;
    for (const auto& task : fs::directory_iterator("/proc/self/task")) {
        std::ifstream in(task.path() / "stat");
        std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        const auto close = stat.rfind(')');
        if (close == std::string::npos) continue;
        std::istringstream fields(stat.substr(close + 1));
        std::string field;
        for (int k = 3; k <= 19 && fields >> field; ++k) {
            if (k == 19) values.push_back(std::stoi(field));
        }
    }
    return values;
}

class ServiceHttp : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        dir_ = new TempDir("http");
        DaemonConfig config = simulator_config(dir_->path / "data");
        config.http.control_token = kToken;
        config.http.worker_nice = kHttpNice;  // not the default, to see that the config reaches the threads
        ServiceOptions options;
        options.config = config;
        service_ = new Service(std::move(options));
        service_->start();
        // Enough probes after dawn to page through; 600x makes a minute of clock 0.1 s.
        const bool captured = wait_for([] { return service_->catalog().totals().probes >= 4; }, 60s);
        ASSERT_TRUE(captured) << "no probes within 60 s";
    }
    static void TearDownTestSuite() {
        delete service_;
        service_ = nullptr;
        delete dir_;
        dir_ = nullptr;
    }
    httplib::Client client() const {
        httplib::Client c("127.0.0.1", service_->http_port());
        c.set_read_timeout(10, 0);
        return c;
    }
    // Paused, and a probe that was in flight has landed: the catalog no longer changes.
    static void wait_until_quiet() {
        std::int64_t stable = -1;
        const bool quiet = wait_for(
            [&] {
                const auto n = service_->catalog().totals().probes;
                const bool same = n == stable;
                stable = n;
                return same && service_->status().state == ServiceState::paused;
            },
            20s, 250ms);
        ASSERT_TRUE(quiet);
    }
    static json body(const httplib::Result& r) { return json::parse(r->body); }
    static void expect_error(const httplib::Result& r, int status, const std::string& code) {
        ASSERT_TRUE(r) << "no response";
        EXPECT_EQ(r->status, status) << r->body;
        EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
        const json j = json::parse(r->body, nullptr, false);
        ASSERT_TRUE(j.is_object()) << r->body;
        EXPECT_EQ(j["error"]["code"], code) << r->body;
        EXPECT_FALSE(j["error"]["message"].get<std::string>().empty());
    }

    static TempDir* dir_;
    static Service* service_;
};
TempDir* ServiceHttp::dir_ = nullptr;
Service* ServiceHttp::service_ = nullptr;

TEST_F(ServiceHttp, CapturesOnlyAfterSunriseAndSaysItIsSimulated) {
    const UtcTime sunrise = test_sunrise();
    const auto all = service_->catalog().all_probes();
    ASSERT_FALSE(all.empty());
    for (const auto& p : all) {
        EXPECT_GE(p.capture_start, sunrise) << format_iso8601_utc(p.capture_start);
        EXPECT_TRUE(p.simulated);
        EXPECT_EQ(p.camera_backend, "sim");
        EXPECT_GE(p.frame_count, 1);
    }
    // The first probe is the first slot after dawn (aligned to the minute) whose sky the frames could
    // measure; every attempt before it is recorded as sky_unmeasurable.
    const auto first = std::chrono::floor<std::chrono::seconds>(all.front().capture_start);
    EXPECT_LT(first - sunrise, 40min);
    const auto before = service_->catalog().failures(sunrise - 120s, all.front().capture_start, 1000);
    for (const auto& f : before) EXPECT_EQ(f.reason.rfind("sky_unmeasurable:", 0), 0u) << f.reason;
    EXPECT_FALSE(before.empty()) << "the sky at civil dawn is too dark for the frames";

    auto c = client();
    auto r = c.Get("/api/v1/status");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200);
    const json s = body(r);
    EXPECT_TRUE(s["camera"]["simulated"].get<bool>());
    EXPECT_EQ(s["camera"]["backend"], "sim");
    EXPECT_TRUE(s["camera"]["connected"].get<bool>());
    // The simulator has no recovery ladder: always connected, nothing to recover.
    EXPECT_FALSE(s["camera"]["recovery"]["ladder"].get<bool>());
    EXPECT_EQ(s["camera"]["recovery"]["step"], "none");
    EXPECT_TRUE(s["camera"]["recovery"]["available"].get<bool>());
    EXPECT_EQ(s["camera"]["recovery"]["consecutive_failures"], 0);
    EXPECT_TRUE(s["camera"]["recovery"]["next_retry_at"].is_null());
    EXPECT_TRUE(s["state"] == "capturing" || s["state"] == "paused") << s.dump();
    EXPECT_FALSE(s["last_probe"].is_null());
    EXPECT_FALSE(s["next_probe_at"].is_null());
    EXPECT_GE(s["probes_today"].get<int>(), 4);
    EXPECT_EQ(s["time_zone"], "Europe/Zurich");
    EXPECT_NEAR(s["clock"]["speed"].get<double>(), 600.0, 1e-6);
    EXPECT_TRUE(s["disk"]["free_bytes"].get<std::uint64_t>() > 0);
}

TEST_F(ServiceHttp, HttpThreadsRunAtTheConfiguredNiceAndCaptureDoesNot) {
    auto c = client();
    ASSERT_TRUE(c.Get("/api/v1/status"));  // a worker has served a request
    const std::vector<int> nice = thread_nice_values();
    // The accept loop and at least the worker that answered.
    EXPECT_GE(std::count(nice.begin(), nice.end(), kHttpNice), 2) << "HTTP threads not at nice " << kHttpNice;
    EXPECT_GE(std::count(nice.begin(), nice.end(), 0), 2) << "the test and capture threads keep nice 0";
}

TEST_F(ServiceHttp, LatestExrReadsBackWithOpenImageIO) {
    auto c = client();
    auto meta = c.Get("/api/v1/probes/latest");
    ASSERT_TRUE(meta);
    ASSERT_EQ(meta->status, 200) << meta->body;
    const json m = body(meta);
    EXPECT_TRUE(m["simulated"].get<bool>());
    EXPECT_EQ(m["frames"].size(), m["frame_count"].get<std::size_t>());

    auto r = c.Get("/api/v1/probes/latest.exr");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200);
    EXPECT_EQ(r->get_header_value("Content-Type"), "image/x-exr");
    EXPECT_NE(r->get_header_value("Content-Disposition").find(".exr\""), std::string::npos);
    EXPECT_FALSE(r->get_header_value("ETag").empty());
    EXPECT_FALSE(r->get_header_value("Last-Modified").empty());
    EXPECT_EQ(r->body.size(), m["exr"]["bytes"].get<std::size_t>());

    const fs::path copy = dir_->path / "downloaded.exr";
    write_text(copy, r->body);
    auto in = OIIO::ImageInput::open(copy.string());
    ASSERT_TRUE(in) << OIIO::geterror();
    const OIIO::ImageSpec& spec = in->spec();
    EXPECT_GT(spec.width, 0);
    EXPECT_GE(spec.nchannels, 3);
    EXPECT_EQ(spec.get_string_attribute("skyprobe:simulated"), "true");
    std::vector<float> pixels(static_cast<std::size_t>(spec.width) * spec.height * spec.nchannels);
    ASSERT_TRUE(in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, pixels.data()));
    double sum = 0.0;
    for (float v : pixels) {
        ASSERT_TRUE(std::isfinite(v));
        sum += v;
    }
    EXPECT_GT(sum, 0.0);

    auto jpg = c.Get("/api/v1/probes/latest.jpg");
    ASSERT_TRUE(jpg);
    ASSERT_EQ(jpg->status, 200);
    EXPECT_EQ(jpg->get_header_value("Content-Type"), "image/jpeg");
    ASSERT_GT(jpg->body.size(), 3u);
    EXPECT_EQ(static_cast<unsigned char>(jpg->body[0]), 0xFF);
    EXPECT_EQ(static_cast<unsigned char>(jpg->body[1]), 0xD8);
}

TEST_F(ServiceHttp, DayListMatchesTheCatalogAndPages) {
    // Freeze the archive so the list and the catalog see the same rows.
    auto c = client();
    const httplib::Headers auth{{"Authorization", std::string("Bearer ") + kToken}};
    ASSERT_EQ(c.Post("/api/v1/pause", auth, "", "text/plain")->status, 200);
    wait_until_quiet();

    const TimeZone zone = TimeZone::load("Europe/Zurich");
    const auto day = zone.local_date(test_sunrise());
    char date[16];
    std::snprintf(date, sizeof date, "%04d-%02u-%02u", static_cast<int>(day.year()), static_cast<unsigned>(day.month()),
                  static_cast<unsigned>(day.day()));
    const auto [begin, end] = zone.local_day_utc(day);
    const std::int64_t expected = service_->catalog().count(begin, end);
    ASSERT_GE(expected, 4);

    auto r = c.Get(std::string("/api/v1/probes?date=") + date);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    json j = body(r);
    EXPECT_EQ(j["count"].get<std::int64_t>(), expected);
    EXPECT_EQ(j["window"]["time_zone"], "Europe/Zurich");
    EXPECT_EQ(j["window"]["from"], format_iso8601_utc(begin));

    // Paging with limit=2 visits every probe once, in order.
    std::vector<std::int64_t> ids;
    std::string next = std::string("/api/v1/probes?date=") + date + "&limit=2";
    for (int page = 0; page < 100 && !next.empty(); ++page) {
        auto p = c.Get(next);
        ASSERT_TRUE(p);
        ASSERT_EQ(p->status, 200) << p->body;
        const json pj = body(p);
        EXPECT_LE(pj["probes"].size(), 2u);
        for (const auto& probe : pj["probes"]) ids.push_back(probe["id"].get<std::int64_t>());
        next = pj.contains("next") ? pj["next"].get<std::string>() : "";
    }
    EXPECT_EQ(static_cast<std::int64_t>(ids.size()), expected);
    EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
    EXPECT_EQ(std::adjacent_find(ids.begin(), ids.end()), ids.end());

    // from/to with the same window agrees.
    auto ft =
        c.Get("/api/v1/probes?from=" + format_iso8601_utc(begin) + "&to=" + format_iso8601_utc(end) + "&limit=1000");
    ASSERT_TRUE(ft);
    ASSERT_EQ(ft->status, 200) << ft->body;
    EXPECT_EQ(body(ft)["count"].get<std::int64_t>(), expected);
    // The day before has none.
    auto before = c.Get("/api/v1/probes?date=2026-06-20");
    ASSERT_EQ(before->status, 200);
    EXPECT_EQ(body(before)["count"], 0);

    // One probe by id, with frames, and the same status figure.
    const auto id = ids.front();
    auto one = c.Get("/api/v1/probes/" + std::to_string(id));
    ASSERT_EQ(one->status, 200);
    EXPECT_EQ(body(one)["id"], id);
    EXPECT_FALSE(body(one)["frames"].empty());
    ASSERT_EQ(c.Post("/api/v1/resume", auth, "", "text/plain")->status, 200);
}

TEST_F(ServiceHttp, DownloadsHonourETagAndRange) {
    auto c = client();
    const auto latest = service_->catalog().latest();
    ASSERT_TRUE(latest);
    const std::string url = "/api/v1/probes/" + std::to_string(latest->id) + ".exr";
    auto full = c.Get(url);
    ASSERT_EQ(full->status, 200);
    const std::string etag = full->get_header_value("ETag");
    ASSERT_FALSE(etag.empty());
    EXPECT_NE(etag.find(latest->exr_sha256), std::string::npos);

    auto cached = c.Get(url, {{"If-None-Match", etag}});
    ASSERT_TRUE(cached);
    EXPECT_EQ(cached->status, 304);
    EXPECT_TRUE(cached->body.empty());
    EXPECT_EQ(c.Get(url, {{"If-None-Match", "\"other\""}})->status, 200);

    auto part = c.Get(url, {{"Range", "bytes=10-109"}});
    ASSERT_TRUE(part);
    EXPECT_EQ(part->status, 206);
    EXPECT_EQ(part->body, full->body.substr(10, 100));
    EXPECT_EQ(part->get_header_value("Content-Range"), "bytes 10-109/" + std::to_string(full->body.size()));

    auto tail = c.Get(url, {{"Range", "bytes=-16"}});
    ASSERT_EQ(tail->status, 206);
    EXPECT_EQ(tail->body, full->body.substr(full->body.size() - 16));

    auto open_end = c.Get(url, {{"Range", "bytes=" + std::to_string(full->body.size() - 5) + "-"}});
    ASSERT_EQ(open_end->status, 206);
    EXPECT_EQ(open_end->body, full->body.substr(full->body.size() - 5));

    auto beyond = c.Get(url, {{"Range", "bytes=" + std::to_string(full->body.size()) + "-"}});
    ASSERT_TRUE(beyond);
    EXPECT_EQ(beyond->status, 416);
    EXPECT_EQ(beyond->get_header_value("Content-Range"), "bytes */" + std::to_string(full->body.size()));
    EXPECT_EQ(c.Get(url, {{"Range", "bytes=abc"}})->status, 416);

    // Ends past EOF clamped, at most 16 ranges, multipart framing whose Content-Length is the
    // body's, and JSON answers never cut.
    const std::string size = std::to_string(full->body.size());

    auto clamped = c.Get(url, {{"Range", "bytes=10-99999999999"}});
    ASSERT_TRUE(clamped);
    EXPECT_EQ(clamped->status, 206);
    EXPECT_EQ(clamped->body, full->body.substr(10));
    EXPECT_EQ(clamped->get_header_value("Content-Range"),
              "bytes 10-" + std::to_string(full->body.size() - 1) + "/" + size);

    auto multi = c.Get(url, {{"Range", "bytes=0-3, 10-18, -4"}});
    ASSERT_TRUE(multi);
    EXPECT_EQ(multi->status, 206);
    const std::string type = multi->get_header_value("Content-Type");
    ASSERT_EQ(type.rfind("multipart/byteranges; boundary=", 0), 0u) << type;
    const std::string boundary = type.substr(type.find('=') + 1);
    EXPECT_EQ(multi->get_header_value("Content-Length"), std::to_string(multi->body.size()));
    const std::string expected =
        "--" + boundary + "\r\nContent-Type: image/x-exr\r\nContent-Range: bytes 0-3/" + size + "\r\n\r\n" +
        full->body.substr(0, 4) + "\r\n--" + boundary + "\r\nContent-Type: image/x-exr\r\nContent-Range: bytes 10-18/" +
        size + "\r\n\r\n" + full->body.substr(10, 9) + "\r\n--" + boundary +
        "\r\nContent-Type: image/x-exr\r\nContent-Range: bytes " + std::to_string(full->body.size() - 4) + "-" +
        std::to_string(full->body.size() - 1) + "/" + size + "\r\n\r\n" + full->body.substr(full->body.size() - 4) +
        "\r\n--" + boundary + "--\r\n";
    EXPECT_EQ(multi->body, expected);

    std::string many = "bytes=0-0";
    for (int i = 1; i <= 16; ++i) many += "," + std::to_string(i) + "-" + std::to_string(i);
    expect_error(c.Get(url, {{"Range", many}}), 416, "too_many_ranges");

    auto status = c.Get("/api/v1/status", {{"Range", "bytes=0-9"}});
    ASSERT_TRUE(status);
    EXPECT_EQ(status->status, 200);
    EXPECT_TRUE(json::parse(status->body, nullptr, false).is_object()) << status->body;
}

// "latest" changes: never `immutable`; a numbered probe's files are. "*" matches only as the
// whole If-None-Match; "{id}.jpg.exr" is no file.
TEST_F(ServiceHttp, CachingHeadersAndNamesAreExact) {
    auto c = client();
    const auto latest = service_->catalog().latest();
    ASSERT_TRUE(latest);
    const std::string id = std::to_string(latest->id);
    for (const char* file : {"latest.exr", "latest.jpg"}) {
        auto r = c.Get(std::string("/api/v1/probes/") + file, {{"If-None-Match", "\"x\""}});
        ASSERT_TRUE(r);
        EXPECT_EQ(r->get_header_value("Cache-Control").find("immutable"), std::string::npos) << file;
        EXPECT_EQ(r->get_header_value("Cache-Control"), "no-cache") << file;
    }
    auto numbered = c.Get("/api/v1/probes/" + id + ".exr");
    EXPECT_NE(numbered->get_header_value("Cache-Control").find("immutable"), std::string::npos);
    EXPECT_EQ(c.Get("/api/v1/probes/" + id + ".exr", {{"If-None-Match", "*"}})->status, 304);
    EXPECT_EQ(c.Get("/api/v1/probes/" + id + ".exr", {{"If-None-Match", "\"a*b\""}})->status, 200);
    EXPECT_EQ(c.Get("/api/v1/probes/" + id + ".exr", {{"If-None-Match", "\"x\", *"}})->status, 200);
    expect_error(c.Get("/api/v1/probes/" + id + ".jpg.exr"), 400, "bad_id");
}

TEST_F(ServiceHttp, ControlNeedsTheBearerToken) {
    auto c = client();
    expect_error(c.Post("/api/v1/capture", "", "text/plain"), 401, "unauthorized");
    expect_error(c.Post("/api/v1/capture", {{"Authorization", "Bearer wrong"}}, "", "text/plain"), 401, "unauthorized");
    expect_error(c.Post("/api/v1/pause", {{"Authorization", std::string("Basic ") + kToken}}, "", "text/plain"), 401,
                 "unauthorized");
    const httplib::Headers auth{{"Authorization", std::string("Bearer ") + kToken}};
    auto paused = c.Post("/api/v1/pause", auth, "", "text/plain");
    ASSERT_EQ(paused->status, 200);
    EXPECT_TRUE(wait_for([&] { return body(c.Get("/api/v1/status"))["state"] == "paused"; }, 10s));
    wait_until_quiet();
    EXPECT_TRUE(body(c.Get("/api/v1/status"))["next_probe_at"].is_null());

    // "One probe now" works while paused and adds exactly one probe.
    const auto before = service_->catalog().totals().probes;
    auto now = c.Post("/api/v1/capture", auth, "", "text/plain");
    ASSERT_EQ(now->status, 202);
    EXPECT_TRUE(wait_for([&] { return service_->catalog().totals().probes == before + 1; }, 20s));
    std::this_thread::sleep_for(300ms);  // 3 clock minutes: paused, so nothing more may arrive
    EXPECT_EQ(service_->catalog().totals().probes, before + 1);

    ASSERT_EQ(c.Post("/api/v1/resume", auth, "", "text/plain")->status, 200);
    EXPECT_TRUE(wait_for([&] { return service_->catalog().totals().probes > before + 1; }, 20s));
    expect_error(c.Get("/api/v1/capture"), 404, "not_found");
}

TEST_F(ServiceHttp, BadRequestsGetClearErrors) {
    auto c = client();
    expect_error(c.Get("/api/v1/probes?date=2026-02-30"), 400, "bad_date");
    expect_error(c.Get("/api/v1/probes?date=yesterday"), 400, "bad_date");
    expect_error(c.Get("/api/v1/probes?date=2026-06-21&from=2026-06-21T00:00:00Z"), 400, "bad_parameter");
    expect_error(c.Get("/api/v1/probes?from=2026-06-21T00:00:00"), 400, "bad_parameter");  // no zone
    expect_error(c.Get("/api/v1/probes?from=2026-06-22T00:00:00Z&to=2026-06-21T00:00:00Z"), 400, "bad_parameter");
    // Beyond the nanosecond clock's range (2262): refused, never wrapped into "every probe".
    expect_error(c.Get("/api/v1/probes?from=9999-12-31T23:59:59Z"), 400, "bad_parameter");
    expect_error(c.Get("/api/v1/probes?to=1000-01-01T00:00:00Z"), 400, "bad_parameter");
    expect_error(c.Get("/api/v1/probes?limit=0"), 400, "bad_limit");
    expect_error(c.Get("/api/v1/probes?limit=1001"), 400, "bad_limit");
    expect_error(c.Get("/api/v1/probes?limit=12abc"), 400, "bad_limit");
    expect_error(c.Get("/api/v1/probes?limit=99999999999999999999"), 400, "bad_limit");
    expect_error(c.Get("/api/v1/probes?cursor=not-a-cursor"), 400, "bad_cursor");
    expect_error(c.Get("/api/v1/probes?colour=blue"), 400, "unknown_parameter");
    expect_error(c.Get("/api/v1/probes?limit=1&limit=2"), 400, "repeated_parameter");
    expect_error(c.Get("/api/v1/probes?date=" + std::string(1000, '9')), 400, "parameter_too_long");
    expect_error(c.Get("/api/v1/probes/abc"), 400, "bad_id");
    expect_error(c.Get("/api/v1/probes/-1.exr"), 400, "bad_id");
    expect_error(c.Get("/api/v1/probes/123456789012345678901234"), 400, "bad_id");
    expect_error(c.Get("/api/v1/probes/987654321"), 404, "unknown_probe");
    expect_error(c.Get("/api/v1/probes/987654321.exr"), 404, "unknown_probe");
    expect_error(c.Get("/api/v1/status?verbose=1"), 400, "unknown_parameter");
    expect_error(c.Get("/no/such/thing"), 404, "not_found");
    auto long_uri = c.Get("/api/v1/probes?date=" + std::string(20000, 'x'));
    ASSERT_TRUE(long_uri);
    EXPECT_GE(long_uri->status, 400);
    EXPECT_LT(long_uri->status, 500);
    auto big = c.Post("/api/v1/capture", {{"Authorization", std::string("Bearer ") + kToken}},
                      std::string(1 << 20, 'x'), "application/octet-stream");
    ASSERT_TRUE(big);
    EXPECT_EQ(big->status, 413);
}

// A path or query value that is not valid UTF-8 is echoed in error messages: the answer must be
// a 4xx JSON error (bytes replaced), never an exception that ends the process or leaks its text.
TEST_F(ServiceHttp, RequestsThatAreNotUtf8GetJsonErrorsAndTheServerStaysUp) {
    auto c = client();
    const std::string cut_character = "/" + std::string(97, 'a') + "%e2%82";  // a path cut mid-character
    for (const std::string& target :
         {std::string("/%ff"), std::string("/%c0%ae"), cut_character, std::string("/api/v1/probes/%ff"),
          std::string("/api/v1/probes/1%ff.exr"), std::string("/api/v1/probes?%ff=1"),
          std::string("/api/v1/probes?date=%ff"), std::string("/api/v1/probes?from=%c0%ae"),
          std::string("/api/v1/probes?limit=%fe"), std::string("/api/v1/probes?cursor=%ff%ff")}) {
        auto r = c.Get(target);
        ASSERT_TRUE(r) << target << ": no answer (did the server die?)";
        EXPECT_GE(r->status, 400) << target;
        EXPECT_LT(r->status, 500) << target << " " << r->body;
        EXPECT_FALSE(r->has_header("EXCEPTION_WHAT")) << target;
        EXPECT_EQ(r->get_header_value("Content-Type"), "application/json") << target;
        const json j = json::parse(r->body, nullptr, false);
        ASSERT_TRUE(j.is_object()) << target << " " << r->body;
        EXPECT_TRUE(j["error"]["code"].is_string()) << target;
    }
    auto status = c.Get("/api/v1/status");
    ASSERT_TRUE(status);
    EXPECT_EQ(status->status, 200);
}

TEST_F(ServiceHttp, PathTricksNeverLeaveTheArchive) {
    auto c = client();
    for (const char* path :
         {"/api/v1/probes/../../../../etc/passwd", "/api/v1/probes/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
          "/api/v1/probes/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd", "/api/v1/probes/..%2f..%2fcatalog.sqlite3",
          "/../../etc/passwd", "/api/v1/probes/1%00.exr", "/api/v1/probes/1.exr/../../catalog.sqlite3",
          "/api/v1/probes/catalog.sqlite3", "/api/v1/probes/latest.sqlite3"}) {
        auto r = c.Get(path);
        ASSERT_TRUE(r) << path;
        EXPECT_GE(r->status, 400) << path;
        EXPECT_LT(r->status, 500) << path;
        EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
        EXPECT_EQ(r->body.find("SQLite format"), std::string::npos) << path;
    }
}

TEST_F(ServiceHttp, HealthAndPrometheusMetrics) {
    auto c = client();
    auto h = c.Get("/healthz");
    ASSERT_EQ(h->status, 200);
    EXPECT_EQ(body(h)["status"], "ok");
    auto m = c.Get("/metrics");
    ASSERT_EQ(m->status, 200);
    EXPECT_NE(m->get_header_value("Content-Type").find("text/plain"), std::string::npos);
    for (const char* name :
         {"skyprobe_probes_total ", "skyprobe_frames_total ", "skyprobe_failures_total{kind=\"camera\"}",
          "skyprobe_probe_duration_seconds_sum", "skyprobe_disk_free_bytes ", "skyprobe_camera_available 1",
          "skyprobe_camera_simulated 1", "# TYPE skyprobe_probes_total counter", "skyprobe_camera_recovery_ladder 0",
          "skyprobe_camera_recovery_steps_total{step=\"reopen\"} 0",
          "# TYPE skyprobe_camera_recovery_steps_total counter"}) {
        EXPECT_NE(m->body.find(name), std::string::npos) << name;
    }
}

TEST(ServiceControl, RefusedWhenNoTokenIsConfigured) {
    TempDir dir("notoken");
    ServiceOptions options;
    options.config = simulator_config(dir.path / "data", 3600s);  // an hour before dawn: sleeping
    Service service(std::move(options));
    service.start();
    httplib::Client c("127.0.0.1", service.http_port());
    auto r = c.Post("/api/v1/capture", {{"Authorization", "Bearer anything"}}, "", "text/plain");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 403);
    EXPECT_EQ(json::parse(r->body)["error"]["code"], "control_disabled");
    // Before dawn it sleeps until the ephemeris' sunrise slot rather than polling.
    ASSERT_TRUE(wait_for([&] { return service.status().state == ServiceState::sleeping; }, 10s));
    const auto s = json::parse(c.Get("/api/v1/status")->body);
    EXPECT_EQ(s["state"], "sleeping");
    ASSERT_TRUE(s["sleeping_until"].is_string());
    const UtcTime until = parse_iso8601(s["sleeping_until"]);
    EXPECT_GE(until, test_sunrise());
    EXPECT_LT(until - test_sunrise(), 60s + 1s);
    EXPECT_NE(s["state_detail"].get<std::string>().find("sleeping until"), std::string::npos);
    service.stop();
}

}  // namespace
}  // namespace skyprobe::daemon
