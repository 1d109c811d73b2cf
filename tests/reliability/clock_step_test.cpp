// The wall clock stepped back and forward by hours while the daemon captures on the simulator, as
// NTP does to a roof PC that booted without network: no probe is recorded twice or before one
// already recorded, the schedule resumes on its slots, the local day's count follows, and the
// status says what happened.
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>

#include <gtest/gtest.h>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace std::chrono_literals;
using testing_support::simulator_config;
using testing_support::TempDir;
using testing_support::wait_for;

// An accelerated clock whose reading can be stepped. Sleepers behave as on the system clock:
// they wait in steady time and re-read the clock after each wait, so a step back makes them
// sleep until the clock reaches their target again.
class SteppedClock final : public Clock {
public:
    explicit SteppedClock(std::unique_ptr<Clock> inner) : inner_(std::move(inner)) {}
    UtcTime now() const override { return inner_->now() + Duration(offset_ns_.load()); }
    bool sleep_until(UtcTime t) override {
        while (true) {
            const Duration remaining = t - now();
            if (remaining <= Duration::zero()) return true;
            if (!inner_->sleep_until(inner_->now() + remaining)) return false;
        }
    }
    void interrupt() override { inner_->interrupt(); }
    void reset_interrupt() override { inner_->reset_interrupt(); }
    double real_seconds_per_clock_second() const override { return inner_->real_seconds_per_clock_second(); }
    void step(Duration amount) { offset_ns_ += amount.count(); }

private:
    std::unique_ptr<Clock> inner_;
    std::atomic<Duration::rep> offset_ns_{0};
};

TEST(Reliability, ClockStepsBackAndForwardKeepProbesInOrderAndAreReported) {
    TempDir dir("clockstep");
    // Ten minutes past civil dawn, 300x: a slot every 0.2 s of real time, an hour in 12 s.
    const DaemonConfig config = simulator_config(dir.path / "data", -600s, 300.0);
    auto owned = std::make_unique<SteppedClock>(make_accelerated_clock(*config.clock.start, config.clock.speed));
    SteppedClock& clock = *owned;
    ServiceOptions options;
    options.config = config;
    options.clock = std::move(owned);
    options.serve_http = false;
    Service service(std::move(options));
    service.start();
    const auto stored = [&] { return service.catalog().count(std::nullopt, std::nullopt); };

    ASSERT_TRUE(wait_for([&] { return stored() >= 4; }, 60s)) << stored();
    clock.step(-1h);
    const std::int64_t before_back = stored();
    ASSERT_TRUE(wait_for([&] { return service.status().clock_steps.count >= 1; }, 60s));
    const ClockSteps back = service.status().clock_steps;
    EXPECT_NEAR(back.last_amount_s, -3600.0, 60.0);
    ASSERT_TRUE(wait_for([&] { return stored() >= before_back + 4; }, 90s)) << stored();

    clock.step(2h);
    const std::int64_t before_forward = stored();
    ASSERT_TRUE(wait_for([&] { return service.status().clock_steps.count >= 2; }, 60s));
    ASSERT_TRUE(wait_for([&] { return stored() >= before_forward + 4; }, 60s)) << stored();
    const ServiceStatus status = service.status();
    service.stop();

    EXPECT_EQ(status.clock_steps.count, 2u);
    EXPECT_NEAR(status.clock_steps.last_amount_s, 7200.0, 60.0);
    EXPECT_FALSE(status.clock_steps.captures_resume_at);  // a step forward holds nothing back
    ASSERT_TRUE(status.clock_steps.last_seen_at);
    // The schedule is back on its slots: the next probe is within an interval of the clock.
    ASSERT_TRUE(status.next_probe_at);
    EXPECT_LE(*status.next_probe_at - status.clock_now, seconds_to_duration(config.schedule.interval_s));
    // The local day's count is the catalog's for that day.
    const auto [day_begin, day_end] = service.time_zone().local_day_utc(service.time_zone().local_date(status.clock_now));
    EXPECT_EQ(status.probes_today, service.catalog().count(day_begin, day_end));

    // In id order, every probe is later than the one before, and no slot holds two probes.
    const auto rows = service.catalog().all_probes();
    std::printf("reliability clock_steps steps=%llu back_s=%.0f forward_s=%.0f probes=%zu\n",
                static_cast<unsigned long long>(status.clock_steps.count), back.last_amount_s,
                status.clock_steps.last_amount_s, rows.size());
    ASSERT_GE(rows.size(), 12u);
    std::set<std::int64_t> slots;
    const auto interval = seconds_to_duration(config.schedule.interval_s);
    for (std::size_t i = 0; i < rows.size(); ++i) {
        if (i > 0) {
            EXPECT_GT(rows[i].capture_start, rows[i - 1].capture_start) << "probe " << rows[i].id;
            EXPECT_GT(rows[i].id, rows[i - 1].id);
        }
        EXPECT_TRUE(slots.insert((rows[i].capture_start.time_since_epoch() / interval)).second)
            << "two probes in the slot of probe " << rows[i].id;
    }
}

}  // namespace
}  // namespace skyprobe::daemon
