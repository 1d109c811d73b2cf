// The dashboard over real HTTP on 127.0.0.1, the daemon in-process on a clear simulated morning:
// the embedded page, a day's sky strip, a probe's view (compass, the
// sun measured by the products against the ephemeris, the tone curve) and thumbnails; and the preview's tone curve
// itself (the sun's core is the brightest thing in it, the clear sky is blue).
#include <httplib.h>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/daemon/web_assets.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

struct Image {
    int width = 0, height = 0;
    std::vector<unsigned char> rgb;
    const unsigned char* at(int x, int y) const { return &rgb[(static_cast<std::size_t>(y) * width + x) * 3]; }
};

Image decode_jpeg(const std::string& bytes) {
    OIIO::Filesystem::IOMemReader reader(bytes.data(), bytes.size());
    auto in = OIIO::ImageInput::open("x.jpg", nullptr, &reader);
    if (!in) throw std::runtime_error("not a JPEG");
    Image im;
    im.width = in->spec().width;
    im.height = in->spec().height;
    im.rgb.resize(static_cast<std::size_t>(im.width) * im.height * 3);
    in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, im.rgb.data());
    return im;
}

class Dashboard : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        dir_ = new TempDir("dashboard");
        ServiceOptions options;
        options.config = clear_morning_config(dir_->path / "data");
        service_ = new Service(std::move(options));
        service_->start();
        ASSERT_TRUE(wait_for([] { return service_->catalog().totals().probes >= 3; }, 60s)) << "no probes in 60 s";
        service_->pause();
    }
    static void TearDownTestSuite() {
        delete service_;
        delete dir_;
    }
    static httplib::Client client() {
        httplib::Client c("127.0.0.1", service_->http_port());
        c.set_read_timeout(20, 0);
        return c;
    }
    static std::string today() {
        return format_date(service_->time_zone().local_date(service_->catalog().latest()->capture_start));
    }
    static TempDir* dir_;
    static Service* service_;
};
TempDir* Dashboard::dir_ = nullptr;
Service* Dashboard::service_ = nullptr;

TEST_F(Dashboard, ThePageIsServedFromTheBinaryWithItsETag) {
    auto c = client();
    const auto page = c.Get("/");
    ASSERT_TRUE(page);
    EXPECT_EQ(page->status, 200);
    EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
    EXPECT_NE(page->body.find("/ui/app.js"), std::string::npos);
    const std::string etag = page->get_header_value("ETag");
    ASSERT_FALSE(etag.empty());
    const auto again = c.Get("/", {{"If-None-Match", etag}});
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 304);
    for (const auto& asset : web_assets()) {
        if (asset.name == "index.html") continue;
        const auto r = c.Get("/ui/" + std::string(asset.name));
        ASSERT_TRUE(r);
        EXPECT_EQ(r->status, 200) << asset.name;
        EXPECT_EQ(r->body, asset.content) << asset.name;
    }
    const auto missing = c.Get("/ui/nothing.js");
    ASSERT_TRUE(missing);
    EXPECT_EQ(missing->status, 404);
}

TEST_F(Dashboard, TheSkyStripHasOneColumnPerProbe) {
    auto c = client();
    const std::string date = today();
    const auto [begin, end] = service_->time_zone().local_day_utc(parse_date(date));
    const auto r = c.Get("/api/v1/days/" + date + "/sky-strip.jpg");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    const Image strip = decode_jpeg(r->body);
    EXPECT_EQ(strip.width, service_->catalog().count(begin, end));
    EXPECT_EQ(strip.height, kSkyStripHeightPx);
    // The zenith (the middle row) of a clear sky is blue and lit.
    const unsigned char* zenith = strip.at(0, kSkyStripHeightPx / 2);
    EXPECT_GT(zenith[2], zenith[0]);
    EXPECT_GT(zenith[2], 40);
    const auto cached =
        c.Get("/api/v1/days/" + date + "/sky-strip.jpg", {{"If-None-Match", r->get_header_value("ETag")}});
    ASSERT_TRUE(cached);
    EXPECT_EQ(cached->status, 304);
    const auto none = c.Get("/api/v1/days/1999-01-01/sky-strip.jpg");
    ASSERT_TRUE(none);
    EXPECT_EQ(none->status, 404);
    const auto bad = c.Get("/api/v1/days/1999-02-30/sky-strip.jpg");
    ASSERT_TRUE(bad);
    EXPECT_EQ(bad->status, 400);
}

TEST_F(Dashboard, AProbesViewPlacesTheCompassAndTheSun) {
    auto c = client();
    const auto latest = *service_->catalog().latest();
    const auto r = c.Get("/api/v1/probes/" + std::to_string(latest.id) + "/view");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    const json v = json::parse(r->body);
    // North is the image top (the simulator's rig), east to the left looking up.
    EXPECT_EQ(v["compass"][0]["label"], "N");
    EXPECT_NEAR(v["compass"][0]["u"].get<double>(), 0.5, 1e-9);
    EXPECT_LT(v["compass"][0]["v"].get<double>(), 0.1);
    EXPECT_EQ(v["compass"][1]["label"], "E");
    EXPECT_LT(v["compass"][1]["u"].get<double>(), 0.5);
    // On a clear morning the measured sun is where the ephemeris says, within half a degree.
    const json& sun = v["sun"];
    ASSERT_TRUE(sun["measured"].is_object()) << r->body;
    EXPECT_NEAR(sun["measured"]["elevation_deg"].get<double>(), sun["ephemeris"]["elevation_deg"].get<double>(), 0.5);
    EXPECT_NEAR(sun["measured"]["azimuth_deg"].get<double>(), sun["ephemeris"]["azimuth_deg"].get<double>(),
                0.5 / std::cos(sun["ephemeris"]["elevation_deg"].get<double>() * 3.14159265 / 180.0));
    EXPECT_EQ(v["tone_curve"]["white_cd_m2"], v["luminance_cd_m2"]["max"]);
    for (const char* bad : {"/api/v1/probes/0/view", "/api/v1/probes/abc/view"}) {
        const auto e = c.Get(bad);
        ASSERT_TRUE(e);
        EXPECT_EQ(e->status, 400) << bad;
    }
    const auto unknown = c.Get("/api/v1/probes/999999/view");
    ASSERT_TRUE(unknown);
    EXPECT_EQ(unknown->status, 404);
}

TEST_F(Dashboard, ThePreviewShowsTheSunAsItsBrightestPixelAndTheSkyBlue) {
    auto c = client();
    const auto latest = *service_->catalog().latest();
    const std::string id = std::to_string(latest.id);
    const json view = json::parse(c.Get("/api/v1/probes/" + id + "/view")->body);
    const Image preview = decode_jpeg(c.Get("/api/v1/probes/" + id + ".jpg")->body);
    // The brightest preview pixel (sum of channels) sits on the measured sun.
    int best = -1, best_x = 0, best_y = 0;
    for (int y = 0; y < preview.height; ++y)
        for (int x = 0; x < preview.width; ++x) {
            const unsigned char* p = preview.at(x, y);
            const int sum = p[0] + p[1] + p[2];
            if (sum > best) best = sum, best_x = x, best_y = y;
        }
    // Near white: the JPEG's 8x8 blocks soften a disc of one or two pixels.
    EXPECT_GE(best, 3 * 215);
    const double sun_x = view["sun"]["measured"]["u"].get<double>() * preview.width;
    const double sun_y = view["sun"]["measured"]["v"].get<double>() * preview.height;
    EXPECT_LT(std::hypot(best_x + 0.5 - sun_x, best_y + 0.5 - sun_y), 2.5);
    // The sky at the zenith, away from the sun: blue over red, and neither black nor white.
    const unsigned char* zenith = preview.at(preview.width / 2, preview.height / 2);
    EXPECT_GT(zenith[2], zenith[0] + 20);
    EXPECT_GT(zenith[2], 60);
    EXPECT_LT(zenith[2], 240);
}

TEST_F(Dashboard, ThumbnailsAreSmallCachedAndOnlyForPreviews) {
    auto c = client();
    const std::string base = "/api/v1/probes/" + std::to_string(service_->catalog().latest()->id);
    const auto r = c.Get(base + ".jpg?size=thumb");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    // kThumbnailWidthPx wide, or the preview's own width when it is narrower (never scaled up).
    const int preview_width = decode_jpeg(c.Get(base + ".jpg")->body).width;
    EXPECT_EQ(decode_jpeg(r->body).width, std::min(kThumbnailWidthPx, preview_width));
    EXPECT_NE(r->get_header_value("Cache-Control").find("max-age"), std::string::npos);
    const auto again = c.Get(base + ".jpg?size=thumb", {{"If-None-Match", r->get_header_value("ETag")}});
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 304);
    const auto big = c.Get(base + ".jpg?size=huge");
    ASSERT_TRUE(big);
    EXPECT_EQ(big->status, 400);
    const auto exr = c.Get(base + ".exr?size=thumb");
    ASSERT_TRUE(exr);
    EXPECT_EQ(exr->status, 400);
}

}  // namespace
}  // namespace skyprobe::daemon
