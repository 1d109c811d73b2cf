// IANA time zones for "a day in the site's time zone". GCC 12's libstdc++ has no
// std::chrono::tzdb (locate_zone arrived in GCC 13), so this reads the system's compiled TZif
// files (RFC 8536, /usr/share/zoneinfo) and evaluates their POSIX-TZ footer rule for instants past
// the table, without touching the process-wide TZ environment.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "skyprobe/base/clock.hpp"

namespace skyprobe {

class TimeZone {
public:
    static TimeZone utc();
    // Throws std::invalid_argument naming the zone (unknown, path tricks, malformed file).
    static TimeZone load(const std::string& iana_name,
                         const std::filesystem::path& zoneinfo_dir = "/usr/share/zoneinfo");

    const std::string& name() const { return name_; }
    // local = utc + offset
    std::chrono::seconds offset_at(UtcTime t) const;
    std::chrono::year_month_day local_date(UtcTime t) const;
    // The UTC interval [begin, end) of one local calendar day (23, 24 or 25 hours long).
    std::pair<UtcTime, UtcTime> local_day_utc(std::chrono::year_month_day day) const;

    // A parsed POSIX TZ rule ("CET-1CEST,M3.5.0,M10.5.0/3"): public so tests can exercise it.
    struct Rule {
        struct Date {
            enum class Kind { julian_no_leap, zero_based, month_week_day } kind = Kind::month_week_day;
            int day = 0;  // J: 1..365, n: 0..365, M: weekday 0..6
            int month = 0;
            int week = 0;
            std::int64_t time_s = 7200;
        };
        std::int64_t std_offset_s = 0;  // east of UTC
        bool has_dst = false;
        std::int64_t dst_offset_s = 0;
        Date start;
        Date end;
        std::int64_t offset_at(std::int64_t utc_s) const;
    };
    static Rule parse_posix_rule(const std::string& text);  // throws std::invalid_argument

private:
    std::string name_ = "UTC";
    std::vector<std::int64_t> transitions_utc_s_;  // ascending
    std::vector<std::int64_t> offsets_after_s_;    // offset in effect from transitions_utc_s_[i]
    std::int64_t initial_offset_s_ = 0;            // before the first transition
    bool has_rule_ = false;
    Rule rule_;

    std::int64_t offset_at_s(std::int64_t utc_s) const;
};

// "YYYY-MM-DD", strictly (a real calendar date); throws std::invalid_argument naming the text.
std::chrono::year_month_day parse_date(const std::string& text);
// The same form back, e.g. "2026-06-21".
std::string format_date(std::chrono::year_month_day day);

}  // namespace skyprobe
