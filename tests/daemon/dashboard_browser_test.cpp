// The dashboard in a real headless Chromium against the daemon in-process on a clear simulated
// morning (600x clock): it loads with no console error, shows the latest probe, a non-empty chart,
// the sky strip and the archive grid, controls the daemon with the right token and is refused with
// a wrong one, and keeps everything reachable at phone width. Screenshots go to
// <build>/tests/screenshots/.
#include <gtest/gtest.h>

#include "daemon/daemon_test_support.hpp"
#include "daemon/headless_chromium.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;
using nlohmann::json;

constexpr const char* kToken = "dashboard-test-token-0123";

class Browser : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        dir_ = new TempDir("browser");
        DaemonConfig config = clear_morning_config(dir_->path / "data", "scattered");
        config.http.control_token = kToken;
        ServiceOptions options;
        options.config = config;
        service_ = new Service(std::move(options));
        service_->start();
        ASSERT_TRUE(wait_for([] { return service_->catalog().totals().probes >= 6; }, 90s)) << "no probes in 90 s";
        fs::create_directories(screenshots());
    }
    static void TearDownTestSuite() {
        delete service_;
        delete dir_;
    }
    void SetUp() override {
        profile_ = std::make_unique<TempDir>("chromium-profile");
        browser_ = std::make_unique<HeadlessChromium>(profile_->path);
        browser_->set_viewport(1100, 1300, false);
    }
    void TearDown() override {
        browser_.reset();
        profile_.reset();
    }
    static fs::path screenshots() { return fs::path(SKYPROBE_BINARY_DIR) / "tests" / "screenshots"; }
    static std::string url(const std::string& path) {
        return "http://127.0.0.1:" + std::to_string(service_->http_port()) + path;
    }
    static std::string today() {
        return format_date(service_->time_zone().local_date(service_->catalog().latest()->capture_start));
    }
    void expect_no_console_messages() {
        for (const auto& m : browser_->console()) ADD_FAILURE() << "console: " << m;
    }
    // The dashboard's Now view with its latest probe, chart and strip drawn.
    bool wait_for_now_view() {
        return browser_->wait_until(
            "(() => { const img = document.querySelector('#latest .preview img');"
            " const strip = document.getElementById('strip');"
            " const series = document.querySelectorAll('#chart path.series');"
            " return img && img.complete && img.naturalWidth > 0 && strip.complete && strip.naturalWidth > 0 &&"
            " series.length === 6 && series[0].getAttribute('d').includes('L') &&"
            " document.querySelector('#now #state') !== null; })()",
            30s);
    }

    static TempDir* dir_;
    static Service* service_;
    std::unique_ptr<TempDir> profile_;
    std::unique_ptr<HeadlessChromium> browser_;
};
TempDir* Browser::dir_ = nullptr;
Service* Browser::service_ = nullptr;

TEST_F(Browser, NowShowsTheLatestProbeTheChartAndTheStripWithNoConsoleError) {
    browser_->navigate(url("/"));
    ASSERT_TRUE(wait_for_now_view()) << browser_->evaluate("document.body.innerText");
    // Let one more poll of the status land, then look.
    browser_->wait_until("false", 5500ms);
    browser_->screenshot(screenshots() / "dashboard-desktop.png");
    const std::string text = browser_->evaluate("document.body.innerText");
    EXPECT_NE(text.find("simulated clock"), std::string::npos);
    EXPECT_NE(text.find("Tone curve: filmic log"), std::string::npos);
    EXPECT_NE(text.find("Sun (measured)"), std::string::npos);
    EXPECT_EQ(browser_->evaluate("document.querySelectorAll('#latest .preview svg text').length"), 4);  // N E S W
    for (const char* name : {"GHI", "DHI", "DNI", "cloud fraction", "sun elevation", "frames per probe"})
        EXPECT_EQ(browser_->evaluate("document.querySelector('#chart-title').textContent.includes('" +
                                     std::string(name) + "')"),
                  true)
            << name;
    expect_no_console_messages();
}

TEST_F(Browser, TheArchiveShowsTheCalendarAndTheDaysThumbnails) {
    const std::string date = today();
    browser_->navigate(url("/#/archive/" + date));
    // The thumbnails load lazily: bring the grid into view first.
    ASSERT_TRUE(browser_->wait_until("document.querySelectorAll('#grid img').length >= 6", 30s));
    browser_->evaluate("document.getElementById('grid').scrollIntoView(); true");
    ASSERT_TRUE(browser_->wait_until(
        "document.querySelectorAll('#grid img').length >= 6 && "
        "[...document.querySelectorAll('#grid img')].slice(0, 6).every((i) => i.complete && i.naturalWidth > 0)",
        60s))
        << browser_->evaluate("document.body.innerText");
    EXPECT_EQ(browser_->evaluate("document.querySelector('#calendar a[href=\"#/archive/" + date + "\"]') !== null"),
              true);
    browser_->screenshot(screenshots() / "dashboard-archive.png");
    // One probe's page, from its thumbnail.
    browser_->evaluate("document.querySelector('#grid a').click()");
    ASSERT_TRUE(browser_->wait_until(
        "!document.getElementById('view-probe').hidden && document.querySelector('#probe .preview img') !== null &&"
        " document.querySelector('#probe ol') !== null",
        20s));
    expect_no_console_messages();
}

TEST_F(Browser, ControlWorksWithTheRightTokenAndIsRefusedWithAWrongOne) {
    browser_->navigate(url("/#/control"));
    ASSERT_TRUE(browser_->wait_until("!document.getElementById('view-control').hidden", 20s));
    EXPECT_EQ(browser_->evaluate("document.getElementById('controls').hidden"), true);  // no token yet
    auto unlock = [&](const std::string& token) {
        browser_->evaluate("document.getElementById('token').value = '" + token +
                           "'; document.getElementById('token-form').requestSubmit(); true");
    };
    auto press = [&](const std::string& action) {
        browser_->evaluate(
            "document.getElementById('control-result').textContent = '';"
            "document.querySelector('#controls [data-action=" +
            action + "]').click(); true");
        return browser_->wait_until("document.getElementById('control-result').textContent !== ''", 10s);
    };
    unlock("wrong-token-wrong-token");
    ASSERT_EQ(browser_->evaluate("document.getElementById('controls').hidden"), false);
    ASSERT_TRUE(press("pause"));
    EXPECT_NE(
        browser_->evaluate("document.getElementById('control-result').textContent").get<std::string>().find("refused"),
        std::string::npos);
    EXPECT_FALSE(service_->status().paused);
    EXPECT_EQ(browser_->evaluate("document.getElementById('controls').hidden"), true);  // a 401 forgets the token

    unlock(kToken);
    ASSERT_TRUE(press("pause"));
    EXPECT_TRUE(wait_for([] { return service_->status().paused; }, 5s));
    EXPECT_TRUE(browser_->wait_until("document.getElementById('state').textContent.startsWith('paused')", 10s));
    ASSERT_TRUE(press("resume"));
    EXPECT_TRUE(wait_for([] { return !service_->status().paused; }, 5s));
    ASSERT_TRUE(press("capture"));
    EXPECT_NE(
        browser_->evaluate("document.getElementById('control-result').textContent").get<std::string>().find("capture"),
        std::string::npos);
    // The token lives in the tab's sessionStorage only, never in the address.
    EXPECT_EQ(browser_->evaluate("sessionStorage.getItem('skyprobe.control_token')"), kToken);
    EXPECT_EQ(browser_->evaluate("location.href.includes('" + std::string(kToken) + "')"), false);
    browser_->screenshot(screenshots() / "dashboard-control.png");
    for (const auto& m : browser_->console()) {
        // The wrong token's 401 is the one failed request the page is expected to log.
        if (m.find("401") == std::string::npos) ADD_FAILURE() << "console: " << m;
    }
}

TEST_F(Browser, APhoneWidthKeepsEverythingReachable) {
    browser_->set_viewport(375, 812, true);
    browser_->navigate(url("/"));
    ASSERT_TRUE(wait_for_now_view());
    EXPECT_EQ(browser_->evaluate("document.documentElement.scrollWidth <= window.innerWidth"), true)
        << browser_->evaluate("document.documentElement.scrollWidth");
    // Every link and button lies within the screen's width (the skip link waits off-screen for focus).
    EXPECT_EQ(browser_->evaluate(
                  "[...document.querySelectorAll('a, button, input')].filter((e) => e.offsetParent !== null && "
                  "e.className !== 'skip').filter((e) => { const r = e.getBoundingClientRect(); "
                  "return r.left < 0 || r.right > window.innerWidth; }).map((e) => e.outerHTML.slice(0, 80))"),
              json::array());
    browser_->screenshot(screenshots() / "dashboard-phone.png", true);
    // Keyboard: Tab from the top reaches the skip link, then the navigation.
    browser_->page("Input.dispatchKeyEvent",
                   {{"type", "keyDown"}, {"key", "Tab"}, {"code", "Tab"}, {"windowsVirtualKeyCode", 9}});
    browser_->page("Input.dispatchKeyEvent",
                   {{"type", "keyUp"}, {"key", "Tab"}, {"code", "Tab"}, {"windowsVirtualKeyCode", 9}});
    EXPECT_EQ(browser_->evaluate("document.activeElement.className"), "skip");
    expect_no_console_messages();
}

}  // namespace
}  // namespace skyprobe::daemon
