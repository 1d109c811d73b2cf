// The camera's recovery ladder as GET /api/v1/status and /metrics show it, over real HTTP on
// 127.0.0.1: a simulated camera behind a real RecoveringCamera whose cable can be "pulled". The
// ladder climbs to unavailable, the status says which step it is on, how many failures, the last
// one and when it retries; plugging it back in recovers and the counters say so.
#include <httplib.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/capture/recovery.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

// The simulator behind a plug: while pulled, frames and opens fail as a gone USB camera does.
struct Plug {
    std::atomic<bool> pulled{false};
};

class PluggedCamera final : public Camera {
public:
    PluggedCamera(SimulatedCamera& sim, Plug& plug) : sim_(sim), plug_(plug) {}
    CameraIdentity identity() const override { return sim_.identity(); }
    CameraCapabilities capabilities() const override { return sim_.capabilities(); }
    RawFrame capture(const CaptureRequest& request) override {
        if (plug_.pulled) throw CameraError(CameraError::Kind::disconnected, "test: cable pulled");
        return sim_.capture(request);
    }

private:
    SimulatedCamera& sim_;
    Plug& plug_;
};

class PluggedConnector final : public CameraConnector {
public:
    PluggedConnector(std::unique_ptr<SimulatedCamera> sim, Plug& plug) : sim_(std::move(sim)), plug_(plug) {}
    std::unique_ptr<Camera> open() override { return attempt("open"); }
    void reset_device() override {
        throw CameraError(CameraError::Kind::unsupported, "test:plug has no USB device to reset");
    }
    std::unique_ptr<Camera> autodetect() override { return attempt("autodetect"); }
    std::string describe() const override { return "test:plug"; }

private:
    std::unique_ptr<Camera> attempt(const std::string& what) {
        if (plug_.pulled) throw CameraError(CameraError::Kind::disconnected, "test: no camera on " + what);
        return std::make_unique<PluggedCamera>(*sim_, plug_);
    }
    std::unique_ptr<SimulatedCamera> sim_;
    Plug& plug_;
};

CameraFactory plugged_factory(Plug& plug, double initial_backoff_s = 30.0) {
    return [&plug, initial_backoff_s](const DaemonConfig& config, Clock& clock) {
        SceneConfig scene;
        scene.site = config.site.site;
        scene.weather = weather_preset_from_name(config.camera.simulator.scene);
        SimRigConfig rig = SimRigConfig::with_size(config.camera.simulator.width_px, config.camera.simulator.height_px);
        rig.timing = TimingProfile::modern();
        auto sim = std::make_unique<SimulatedCamera>(scene, rig, clock);
        Calibration calibration = sim->true_calibration();
        RecoveryPolicy policy;
        policy.initial_backoff_s = initial_backoff_s;  // clock seconds: 30 s is 50 ms real at 600x
        policy.max_backoff_s = 60.0;
        auto camera =
            std::make_unique<RecoveringCamera>(std::make_unique<PluggedConnector>(std::move(sim), plug), clock, policy);
        return CameraSetup(std::move(camera), std::move(calibration));
    };
}

// The value of one Prometheus sample line ("name{labels} value"), or -1 when absent.
double metric_value(const std::string& text, const std::string& series) {
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind(series + " ", 0) == 0) return std::stod(line.substr(series.size() + 1));
    }
    return -1.0;
}

TEST(CameraHealth, TheRecoveryLadderShowsInStatusAndMetrics) {
    TempDir dir("health");
    Plug plug;
    ServiceOptions options;
    options.config = simulator_config(dir.path / "data", 10s);
    options.config.camera.simulator.width_px = 300;
    options.config.camera.simulator.height_px = 200;
    options.camera_factory = plugged_factory(plug);
    Service service(std::move(options));
    service.start();
    httplib::Client c("127.0.0.1", service.http_port());
    c.set_read_timeout(10, 0);
    auto status = [&] {
        auto r = c.Get("/api/v1/status");
        if (!r || r->status != 200) return json();
        return json::parse(r->body);
    };
    auto metrics = [&] {
        auto r = c.Get("/metrics");
        return r && r->status == 200 ? r->body : std::string();
    };
    ASSERT_TRUE(wait_for([&] { return service.catalog().totals().probes >= 1; }, 30s));

    json s = status();
    const json& rec = s["camera"]["recovery"];
    EXPECT_TRUE(rec["ladder"].get<bool>()) << s.dump(2);
    EXPECT_EQ(rec["step"], "none");
    EXPECT_TRUE(rec["available"].get<bool>());
    EXPECT_EQ(rec["port"], "test:plug");
    EXPECT_EQ(rec["consecutive_failures"], 0);
    EXPECT_TRUE(rec["last_failure"].is_null());
    EXPECT_TRUE(rec["next_retry_at"].is_null());
    EXPECT_GE(rec["frames_ok"].get<int>(), 1);
    EXPECT_TRUE(s["camera"]["connected"].get<bool>());
    std::string m = metrics();
    EXPECT_EQ(metric_value(m, "skyprobe_camera_recovery_ladder"), 1.0);
    EXPECT_EQ(metric_value(m, "skyprobe_camera_available"), 1.0);

    // Pull the cable: retry -> reopen -> (no USB reset here) -> autodetect -> unavailable.
    plug.pulled = true;
    ASSERT_TRUE(wait_for([&] { return status()["camera"]["recovery"]["step"] == "unavailable"; }, 30s))
        << status().dump(2);
    s = status();
    const json& down = s["camera"]["recovery"];
    EXPECT_FALSE(s["camera"]["connected"].get<bool>());
    EXPECT_FALSE(down["available"].get<bool>());
    EXPECT_EQ(s["state"], "degraded") << s.dump(2);
    EXPECT_NE(std::find(s["degraded_reasons"].begin(), s["degraded_reasons"].end(), "camera_unavailable"),
              s["degraded_reasons"].end());
    EXPECT_GE(down["consecutive_failures"].get<int>(), 1);
    ASSERT_TRUE(down["last_failure"].is_object()) << down.dump(2);
    EXPECT_NE(down["last_failure"]["message"].get<std::string>().find("test: "), std::string::npos);
    EXPECT_EQ(down["last_failure"]["kind"], "disconnected");
    EXPECT_TRUE(down["last_failure"]["time"].is_string());
    EXPECT_EQ(down["last_step"], "unavailable");
    ASSERT_TRUE(down["unavailable_since"].is_string());
    ASSERT_TRUE(down["backoff_until"].is_string());
    ASSERT_TRUE(down["next_retry_at"].is_string()) << down.dump(2);
    EXPECT_GE(parse_iso8601(down["next_retry_at"]), parse_iso8601(down["backoff_until"]));
    EXPECT_GT(parse_iso8601(down["backoff_until"]), parse_iso8601(down["unavailable_since"]));
    EXPECT_GE(down["steps"]["retry_frame"].get<int>() + down["steps"]["reopen"].get<int>(), 1);
    EXPECT_GE(down["steps"]["autodetect"].get<int>(), 1);
    EXPECT_GE(down["steps"]["unavailable"].get<int>(), 1);
    EXPECT_NE(s["state_detail"].get<std::string>().find("camera_unavailable"), std::string::npos);
    m = metrics();
    EXPECT_EQ(metric_value(m, "skyprobe_camera_available"), 0.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_recovery_steps_total{step=\"reopen\"}"), 1.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_recovery_steps_total{step=\"autodetect\"}"), 1.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_recovery_steps_total{step=\"unavailable\"}"), 1.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_recovery_steps_total{step=\"usb_reset\"}"), 0.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_consecutive_failures"), 1.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_frames_total{result=\"failed\"}"), 1.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_failures_total{kind=\"camera\"}"), 1.0) << m;
    const auto probes_while_down = service.catalog().totals().probes;

    // Plug it back in: after the backoff the ladder reconnects and the next probe is archived.
    plug.pulled = false;
    ASSERT_TRUE(wait_for(
        [&] {
            const json now = status();
            return now["camera"]["connected"] == true && now["camera"]["recovery"]["step"] == "none" &&
                   service.catalog().totals().probes > probes_while_down;
        },
        30s))
        << status().dump(2);
    s = status();
    EXPECT_EQ(s["camera"]["recovery"]["consecutive_failures"], 0);
    EXPECT_TRUE(s["camera"]["recovery"]["next_retry_at"].is_null());
    EXPECT_GE(s["camera"]["recovery"]["recoveries"].get<int>(), 1);
    // The last failure stays visible after the recovery, for whoever looks later.
    EXPECT_TRUE(s["camera"]["recovery"]["last_failure"].is_object());
    m = metrics();
    EXPECT_EQ(metric_value(m, "skyprobe_camera_available"), 1.0) << m;
    EXPECT_GE(metric_value(m, "skyprobe_camera_recoveries_total"), 1.0) << m;
    EXPECT_EQ(metric_value(m, "skyprobe_camera_consecutive_failures"), 0.0) << m;
    service.stop();
}

// A clock that moves only as far as the test lets it: a sleep to a time within the gate returns at
// once (time jumps there, as on a ManualClock); a sleep beyond it waits until the gate moves or
// interrupt(). What the loop is waiting for is visible, so a test can tell when it would wake.
class GatedClock final : public Clock {
public:
    GatedClock(UtcTime start, UtcTime gate) : now_(start), gate_(gate) {}
    UtcTime now() const override {
        std::lock_guard lock(mutex_);
        return now_;
    }
    bool sleep_until(UtcTime t) override {
        std::unique_lock lock(mutex_);
        while (!interrupted_ && t > gate_) {
            blocked_until_ = t;
            cond_.notify_all();
            cond_.wait(lock);
        }
        blocked_until_.reset();
        if (interrupted_) return false;
        if (t > now_) now_ = t;
        return true;
    }
    void interrupt() override {
        std::lock_guard lock(mutex_);
        interrupted_ = true;
        cond_.notify_all();
    }
    void reset_interrupt() override {
        std::lock_guard lock(mutex_);
        interrupted_ = false;
    }
    double real_seconds_per_clock_second() const override { return 0.0; }
    void open_until(UtcTime gate) {
        std::lock_guard lock(mutex_);
        gate_ = gate;
        cond_.notify_all();
    }
    // The time a sleeper is blocked waiting for, if one is.
    std::optional<UtcTime> blocked_until() const {
        std::lock_guard lock(mutex_);
        return blocked_until_;
    }

private:
    mutable std::mutex mutex_;
    std::condition_variable cond_;
    UtcTime now_;
    UtcTime gate_;
    bool interrupted_ = false;
    std::optional<UtcTime> blocked_until_;
};

// The ladder reconnects when its backoff ends, not at the next probe slot: the loop sleeps until
// the backoff's end, reconnects, and `connected` is true before the next slot, with no frame taken.
TEST(CameraHealth, TheLoopReconnectsWhenTheBackoffEndsNotAtTheNextSlot) {
    TempDir dir("reconnect");
    Plug plug;
    const UtcTime t0 = parse_iso8601("2026-06-21T10:00:05Z");  // high sun at the test site
    auto clock_owned = std::make_unique<GatedClock>(t0, parse_iso8601("2026-06-21T10:01:50Z"));
    GatedClock& clock = *clock_owned;
    ServiceOptions options;
    options.config = simulator_config(dir.path / "data", 10s);
    options.config.clock.speed = 1.0;
    options.config.clock.start.reset();
    options.config.schedule.interval_s = 60.0;
    options.clock = std::move(clock_owned);
    options.camera_factory = plugged_factory(plug, 30.0);
    options.serve_http = false;
    Service service(std::move(options));
    service.start();
    const UtcTime slot2 = parse_iso8601("2026-06-21T10:02:00Z");
    const UtcTime slot3 = parse_iso8601("2026-06-21T10:03:00Z");

    // The 10:01 probe is archived; the loop then waits for the 10:02 slot, beyond the gate.
    ASSERT_TRUE(
        wait_for([&] { return service.catalog().totals().probes == 1 && clock.blocked_until() == slot2; }, 30s));

    // Cable pulled: the 10:02 probe fails through the ladder, which waits out a 30 s backoff.
    plug.pulled = true;
    clock.open_until(slot2 + 10s);
    ASSERT_TRUE(wait_for(
        [&] {
            const auto b = clock.blocked_until();
            return b && *b > slot2 + 10s && !service.status().camera_connected;
        },
        30s));
    ServiceStatus s = service.status();
    ASSERT_TRUE(s.camera_recovery.health.next_attempt.has_value());
    const UtcTime backoff_end = *s.camera_recovery.health.next_attempt;
    ASSERT_LT(backoff_end, slot3);
    // The loop sleeps until the backoff ends, not until the next slot (10:03).
    EXPECT_EQ(clock.blocked_until(), backoff_end);
    ASSERT_TRUE(s.camera_recovery.next_retry_at.has_value());
    EXPECT_EQ(*s.camera_recovery.next_retry_at, backoff_end);
    EXPECT_EQ(s.camera_recovery.step, "unavailable");
    const std::uint64_t frames_ok_before = s.camera_recovery.health.frames_ok;

    // Plugged back in; time may run to just past the backoff, still before the 10:03 slot.
    plug.pulled = false;
    clock.open_until(backoff_end + 5s);
    ASSERT_TRUE(wait_for([&] { return service.status().camera_connected; }, 30s))
        << "still disconnected at " << format_iso8601_utc(clock.now());
    s = service.status();
    EXPECT_LT(s.clock_now, slot3);
    EXPECT_TRUE(s.camera_recovery.health.available);
    EXPECT_GE(s.camera_recovery.reconnect_attempts, 1u);
    EXPECT_EQ(s.camera_recovery.health.frames_ok, frames_ok_before);  // reconnected without a frame
    EXPECT_EQ(service.catalog().totals().probes, 1);
    EXPECT_TRUE(s.camera_recovery.next_retry_at == std::nullopt);
    EXPECT_TRUE(std::find(s.degraded_reasons.begin(), s.degraded_reasons.end(), "camera_unavailable") ==
                s.degraded_reasons.end());

    // And the 10:03 probe is taken and archived on the reconnected camera.
    clock.open_until(slot3 + 50s);
    ASSERT_TRUE(wait_for([&] { return service.catalog().totals().probes == 2; }, 30s));
    service.stop();
}

}  // namespace
}  // namespace skyprobe::daemon
