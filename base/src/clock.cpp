#include "skyprobe/base/clock.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace skyprobe {

namespace {

struct CivilTime {
    std::chrono::year_month_day date;
    std::chrono::hh_mm_ss<std::chrono::milliseconds> time_of_day;
};

CivilTime civil_ms(UtcTime t) {
    const auto ms = std::chrono::floor<std::chrono::milliseconds>(t);
    const auto day = std::chrono::floor<std::chrono::days>(ms);
    return {std::chrono::year_month_day{day}, std::chrono::hh_mm_ss<std::chrono::milliseconds>{ms - day}};
}

[[noreturn]] void bad_time(const std::string& text, const std::string& why) {
    throw std::invalid_argument("invalid ISO-8601 time '" + text + "': " + why +
                                " (expected e.g. 2026-12-13T10:15:00Z or 2026-12-13T11:15:00+01:00)");
}

// A tiny cursor over the text so each field's error can say what was expected where.
class Cursor {
public:
    explicit Cursor(const std::string& text) : text_(text) {}
    bool done() const { return pos_ >= text_.size(); }
    char peek() const { return done() ? '\0' : text_[pos_]; }
    std::size_t pos() const { return pos_; }
    void skip() { ++pos_; }
    int digits(std::size_t count, const char* field) {
        int value = 0;
        for (std::size_t i = 0; i < count; ++i) {
            if (done() || !std::isdigit(static_cast<unsigned char>(text_[pos_]))) {
                bad_time(text_, std::string("expected ") + std::to_string(count) + " digits for the " + field);
            }
            value = value * 10 + (text_[pos_] - '0');
            ++pos_;
        }
        return value;
    }
    void expect(char c, const char* what) {
        if (peek() != c) {
            bad_time(text_, std::string("expected '") + c + "' " + what);
        }
        ++pos_;
    }

private:
    const std::string& text_;
    std::size_t pos_ = 0;
};

}  // namespace

std::string format_iso8601_utc(UtcTime t) {
    const auto c = civil_ms(t);
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%04d-%02u-%02uT%02d:%02d:%02d.%03dZ", static_cast<int>(c.date.year()),
                  static_cast<unsigned>(c.date.month()), static_cast<unsigned>(c.date.day()),
                  static_cast<int>(c.time_of_day.hours().count()), static_cast<int>(c.time_of_day.minutes().count()),
                  static_cast<int>(c.time_of_day.seconds().count()),
                  static_cast<int>(c.time_of_day.subseconds().count()));
    return buffer;
}

std::string format_compact_utc(UtcTime t) {
    const auto c = civil_ms(t);
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%04d%02u%02uT%02d%02d%02dZ", static_cast<int>(c.date.year()),
                  static_cast<unsigned>(c.date.month()), static_cast<unsigned>(c.date.day()),
                  static_cast<int>(c.time_of_day.hours().count()), static_cast<int>(c.time_of_day.minutes().count()),
                  static_cast<int>(c.time_of_day.seconds().count()));
    return buffer;
}

UtcTime parse_iso8601(const std::string& text) {
    Cursor in(text);
    const int year = in.digits(4, "year");
    in.expect('-', "after the year");
    const int month = in.digits(2, "month");
    in.expect('-', "after the month");
    const int day = in.digits(2, "day");
    if (in.peek() != 'T' && in.peek() != 't' && in.peek() != ' ') {
        bad_time(text, "expected 'T' between date and time");
    }
    in.skip();
    const int hour = in.digits(2, "hour");
    in.expect(':', "after the hour");
    const int minute = in.digits(2, "minute");
    int second = 0;
    Duration fraction{0};
    if (in.peek() == ':') {
        in.skip();
        second = in.digits(2, "second");
        if (in.peek() == '.' || in.peek() == ',') {
            in.skip();
            std::int64_t nanos = 0;
            int count = 0;
            while (std::isdigit(static_cast<unsigned char>(in.peek()))) {
                if (count < 9) {
                    nanos = nanos * 10 + (in.peek() - '0');
                }
                ++count;
                in.skip();
            }
            if (count == 0) {
                bad_time(text, "expected digits after the decimal point");
            }
            for (int i = count; i < 9; ++i) {
                nanos *= 10;
            }
            fraction = Duration{nanos};
        }
    }
    const std::chrono::year_month_day date{std::chrono::year{year}, std::chrono::month{static_cast<unsigned>(month)},
                                           std::chrono::day{static_cast<unsigned>(day)}};
    if (!date.ok()) {
        bad_time(text, "no such calendar date");
    }
    if (hour > 23 || minute > 59 || second > 59) {
        bad_time(text, "time of day out of range");
    }

    std::chrono::minutes offset{0};
    if (in.done()) {
        bad_time(text, "no time zone; add 'Z' for UTC or an offset like +01:00");
    }
    if (in.peek() == 'Z' || in.peek() == 'z') {
        in.skip();
    } else if (in.peek() == '+' || in.peek() == '-') {
        const int sign = in.peek() == '-' ? -1 : 1;
        in.skip();
        const int offset_hours = in.digits(2, "zone hours");
        if (in.peek() == ':') {
            in.skip();
        }
        const int offset_minutes = in.digits(2, "zone minutes");
        if (offset_hours > 23 || offset_minutes > 59) {
            bad_time(text, "zone offset out of range");
        }
        offset = std::chrono::minutes{sign * (offset_hours * 60 + offset_minutes)};
    } else {
        bad_time(text, "expected 'Z' or a zone offset like +01:00 after the time");
    }
    if (!in.done()) {
        bad_time(text, "unexpected characters after the time zone");
    }

    const auto local = std::chrono::sys_days{date} + std::chrono::hours{hour} + std::chrono::minutes{minute} +
                       std::chrono::seconds{second};
    // Times are int64 nanoseconds (1677-09-21 .. 2262-04-11); beyond, the sum below would overflow.
    constexpr std::int64_t kLimitS = std::numeric_limits<std::int64_t>::max() / 1'000'000'000 - 1;
    const std::int64_t utc_s =
        std::chrono::duration_cast<std::chrono::seconds>(local.time_since_epoch() - offset).count();
    if (utc_s < -kLimitS || utc_s > kLimitS) {
        bad_time(text, "outside the years 1678 to 2262 that a nanosecond clock can hold");
    }
    // Local time = UTC + offset, so UTC = local - offset.
    return UtcTime{std::chrono::duration_cast<Duration>(local.time_since_epoch()) + fraction - offset};
}

namespace {

// Sleeps on a condition variable in real time so interrupt() wakes a sleeper at once.
class InterruptibleSleeper {
public:
    // Waits for `real` of steady time (at most an hour per call, so a far-future target cannot
    // overflow the deadline; callers loop); false when interrupted.
    bool wait_for(Duration real) {
        const auto deadline = std::chrono::steady_clock::now() + std::min<Duration>(real, std::chrono::hours(1));
        std::unique_lock lock(mutex_);
        return !cv_.wait_until(lock, deadline, [&] { return interrupted_; });
    }
    bool interrupted() const {
        std::lock_guard lock(mutex_);
        return interrupted_;
    }
    void interrupt() {
        {
            std::lock_guard lock(mutex_);
            interrupted_ = true;
        }
        cv_.notify_all();
    }
    void reset() {
        std::lock_guard lock(mutex_);
        interrupted_ = false;
    }

private:
    mutable std::mutex mutex_;
    std::condition_variable cv_;
    bool interrupted_ = false;
};

// Sleeps in real time for a span of clock time; re-reads now() after each wait because the wall
// clock can be stepped (NTP) while we sleep and a wait is capped at an hour.
class RealTimeSleepingClock : public Clock {
public:
    bool sleep_until(UtcTime t) override {
        while (true) {
            if (sleeper_.interrupted()) {
                return false;
            }
            const Duration remaining = t - now();
            if (remaining <= Duration::zero()) {
                return true;
            }
            const Duration real = seconds_to_duration(duration_to_seconds(remaining) * real_seconds_per_clock_second());
            if (!sleeper_.wait_for(real)) {
                return false;
            }
        }
    }
    void interrupt() override { sleeper_.interrupt(); }
    void reset_interrupt() override { sleeper_.reset(); }

private:
    InterruptibleSleeper sleeper_;
};

class SystemClock final : public RealTimeSleepingClock {
public:
    UtcTime now() const override { return std::chrono::time_point_cast<Duration>(std::chrono::system_clock::now()); }
    double real_seconds_per_clock_second() const override { return 1.0; }
};

class AcceleratedClock final : public RealTimeSleepingClock {
public:
    AcceleratedClock(UtcTime start, double speed)
        : start_(start), real_start_(std::chrono::steady_clock::now()), speed_(speed) {}

    UtcTime now() const override {
        const auto real_elapsed = std::chrono::steady_clock::now() - real_start_;
        const double clock_elapsed_s = std::chrono::duration<double>(real_elapsed).count() * speed_;
        return start_ + seconds_to_duration(clock_elapsed_s);
    }
    double real_seconds_per_clock_second() const override { return 1.0 / speed_; }

private:
    UtcTime start_;
    std::chrono::steady_clock::time_point real_start_;
    double speed_;
};

}  // namespace

std::unique_ptr<Clock> make_system_clock() { return std::make_unique<SystemClock>(); }

std::unique_ptr<Clock> make_accelerated_clock(UtcTime start, double speed) {
    if (!(speed >= 1.0) || !std::isfinite(speed)) {
        throw std::invalid_argument("accelerated clock speed must be a finite number >= 1, got " +
                                    std::to_string(speed));
    }
    return std::make_unique<AcceleratedClock>(start, speed);
}

UtcTime ManualClock::now() const {
    std::lock_guard lock(mutex_);
    return now_;
}

bool ManualClock::sleep_until(UtcTime t) {
    std::lock_guard lock(mutex_);
    if (interrupted_) {
        return false;
    }
    if (t > now_) {
        now_ = t;
    }
    return true;
}

void ManualClock::interrupt() {
    std::lock_guard lock(mutex_);
    interrupted_ = true;
}

void ManualClock::reset_interrupt() {
    std::lock_guard lock(mutex_);
    interrupted_ = false;
}

void ManualClock::advance(Duration d) {
    std::lock_guard lock(mutex_);
    now_ += d;
}

}  // namespace skyprobe
