#include "skyprobe/base/clock.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>

namespace skyprobe {
namespace {

using namespace std::chrono_literals;

UtcTime at(int y, unsigned m, unsigned d, int hh, int mm, int ss, int ms = 0) {
    return UtcTime{std::chrono::sys_days{std::chrono::year{y} / m / d} + std::chrono::hours{hh} +
                   std::chrono::minutes{mm} + std::chrono::seconds{ss} + std::chrono::milliseconds{ms}};
}

TEST(Clock, FormatsIso8601WithMilliseconds) {
    EXPECT_EQ(format_iso8601_utc(at(2026, 12, 13, 10, 15, 0)), "2026-12-13T10:15:00.000Z");
    EXPECT_EQ(format_iso8601_utc(at(2024, 2, 29, 23, 59, 59, 999)), "2024-02-29T23:59:59.999Z");
    // Truncates (not rounds) below the millisecond, so a time never prints as the next second.
    EXPECT_EQ(format_iso8601_utc(at(2026, 1, 1, 0, 0, 0) + 999999us), "2026-01-01T00:00:00.999Z");
    EXPECT_EQ(format_iso8601_utc(at(1969, 12, 31, 23, 59, 59, 500)), "1969-12-31T23:59:59.500Z");
}

TEST(Clock, FormatsCompact) { EXPECT_EQ(format_compact_utc(at(2026, 12, 13, 10, 15, 0, 700)), "20261213T101500Z"); }

TEST(Clock, ParsesZuluAndOffsets) {
    EXPECT_EQ(parse_iso8601("2026-12-13T10:15:00Z"), at(2026, 12, 13, 10, 15, 0));
    EXPECT_EQ(parse_iso8601("2026-12-13T10:15:00.250Z"), at(2026, 12, 13, 10, 15, 0, 250));
    EXPECT_EQ(parse_iso8601("2026-12-13T11:15:00+01:00"), at(2026, 12, 13, 10, 15, 0));
    EXPECT_EQ(parse_iso8601("2003-10-17T12:30:30-07:00"), at(2003, 10, 17, 19, 30, 30));
    EXPECT_EQ(parse_iso8601("2026-12-13T10:15Z"), at(2026, 12, 13, 10, 15, 0));
    EXPECT_EQ(parse_iso8601("2026-12-13T10:15:00+0530"), at(2026, 12, 13, 4, 45, 0));
    EXPECT_EQ(parse_iso8601("2026-12-13T10:15:00.123456789Z") - at(2026, 12, 13, 10, 15, 0), 123456789ns);
}

TEST(Clock, RoundTripsFormattedTimes) {
    const auto t = at(2031, 7, 4, 3, 2, 1, 42);
    EXPECT_EQ(parse_iso8601(format_iso8601_utc(t)), t);
}

TEST(Clock, RejectsTimesWithoutZoneNamingTheInput) {
    try {
        parse_iso8601("2026-12-13T10:15:00");
        FAIL() << "a time without a zone was accepted";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("2026-12-13T10:15:00"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("zone"), std::string::npos) << e.what();
    }
}

TEST(Clock, RejectsMalformedTimes) {
    for (const char* bad :
         {"", "2026-13-01T00:00:00Z", "2026-02-30T00:00:00Z", "2025-02-29T00:00:00Z", "2026-12-13 25:00:00Z",
          "2026-12-13T10:60:00Z", "2026-12-13T10:15:00Q", "2026-12-13T10:15:00Zjunk", "2026-12-13T10:15:00.Z",
          "20261213T101500Z", "2026-12-13T10:15:00+25:00", "yesterday"}) {
        EXPECT_THROW(parse_iso8601(bad), std::invalid_argument) << bad;
    }
}

TEST(ManualClock, SleepsInstantlyAndAdvances) {
    const auto start = at(2026, 6, 21, 12, 0, 0);
    ManualClock clock(start);
    EXPECT_EQ(clock.now(), start);
    EXPECT_TRUE(clock.sleep_for(5s));
    EXPECT_EQ(clock.now(), start + 5s);
    // Sleeping until the past does not move the clock backwards.
    EXPECT_TRUE(clock.sleep_until(start));
    EXPECT_EQ(clock.now(), start + 5s);
    clock.advance(1h);
    EXPECT_EQ(clock.now(), start + 5s + 1h);
    EXPECT_EQ(clock.real_seconds_per_clock_second(), 0.0);
}

TEST(ManualClock, InterruptStopsSleepsUntilReset) {
    ManualClock clock(at(2026, 6, 21, 12, 0, 0));
    clock.interrupt();
    const auto before = clock.now();
    EXPECT_FALSE(clock.sleep_for(10s));
    EXPECT_EQ(clock.now(), before);
    clock.reset_interrupt();
    EXPECT_TRUE(clock.sleep_for(10s));
    EXPECT_EQ(clock.now(), before + 10s);
}

TEST(AcceleratedClock, RejectsSpeedBelowOne) {
    const auto start = at(2026, 6, 21, 12, 0, 0);
    EXPECT_THROW(make_accelerated_clock(start, 0.5), std::invalid_argument);
    EXPECT_THROW(make_accelerated_clock(start, 0.0), std::invalid_argument);
    EXPECT_THROW(make_accelerated_clock(start, std::nan("")), std::invalid_argument);
    EXPECT_THROW(make_accelerated_clock(start, std::numeric_limits<double>::infinity()), std::invalid_argument);
}

TEST(AcceleratedClock, RunsFasterThanRealTime) {
    const auto start = at(2026, 6, 21, 12, 0, 0);
    auto clock = make_accelerated_clock(start, 1000.0);
    EXPECT_DOUBLE_EQ(clock->real_seconds_per_clock_second(), 0.001);
    EXPECT_GE(clock->now(), start);
    // 20 clock seconds at 1000x is 20 ms of real time.
    EXPECT_TRUE(clock->sleep_for(20s));
    EXPECT_GE(clock->now(), start + 20s);
}

TEST(AcceleratedClock, InterruptWakesASleeper) {
    auto clock = make_accelerated_clock(at(2026, 6, 21, 12, 0, 0), 1.0);
    bool result = true;
    std::thread sleeper([&] { result = clock->sleep_for(1h); });
    std::this_thread::sleep_for(10ms);
    clock->interrupt();
    sleeper.join();
    EXPECT_FALSE(result);
    // Later sleeps fail at once until the interrupt is reset.
    EXPECT_FALSE(clock->sleep_for(1h));
    clock->reset_interrupt();
    EXPECT_TRUE(clock->sleep_for(1ms));
}

TEST(SystemClock, IsNearTheSystemTimeAndInterruptible) {
    auto clock = make_system_clock();
    const auto system_now = std::chrono::system_clock::now();
    EXPECT_LT(std::chrono::abs(clock->now() - std::chrono::time_point_cast<Duration>(system_now)), 5s);
    EXPECT_EQ(clock->real_seconds_per_clock_second(), 1.0);
    EXPECT_TRUE(clock->sleep_for(1ms));
    clock->interrupt();
    EXPECT_FALSE(clock->sleep_for(1h));
}

}  // namespace
}  // namespace skyprobe
