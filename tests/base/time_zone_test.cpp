#include "skyprobe/base/time_zone.hpp"

#include <gtest/gtest.h>

#include <unistd.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <vector>

namespace skyprobe {
namespace {

using namespace std::chrono;

UtcTime utc(const std::string& iso) { return parse_iso8601(iso); }

year_month_day ymd(int y, unsigned m, unsigned d) { return year{y} / month{m} / day{d}; }

TEST(TimeZone, UtcDaysAreTwentyFourHours) {
    const auto [begin, end] = TimeZone::utc().local_day_utc(ymd(2026, 12, 13));
    EXPECT_EQ(begin, utc("2026-12-13T00:00:00Z"));
    EXPECT_EQ(end, utc("2026-12-14T00:00:00Z"));
}

struct DayCase {
    const char* zone;
    year_month_day day;
    const char* begin;
    const char* end;
};

class LocalDays : public ::testing::TestWithParam<DayCase> {};

TEST_P(LocalDays, MatchTheTzDatabase) {
    // Expected instants computed with Python's zoneinfo from the same tzdata.
    const DayCase& c = GetParam();
    const TimeZone zone = TimeZone::load(c.zone);
    const auto [begin, end] = zone.local_day_utc(c.day);
    EXPECT_EQ(format_iso8601_utc(begin), format_iso8601_utc(utc(c.begin))) << c.zone;
    EXPECT_EQ(format_iso8601_utc(end), format_iso8601_utc(utc(c.end))) << c.zone;
}

INSTANTIATE_TEST_SUITE_P(
    Zones, LocalDays,
    ::testing::Values(DayCase{"Europe/Zurich", ymd(2026, 12, 13), "2026-12-12T23:00:00Z", "2026-12-13T23:00:00Z"},
                      // 23-hour spring-forward day and 25-hour fall-back day
                      DayCase{"Europe/Zurich", ymd(2026, 3, 29), "2026-03-28T23:00:00Z", "2026-03-29T22:00:00Z"},
                      DayCase{"Europe/Zurich", ymd(2026, 10, 25), "2026-10-24T22:00:00Z", "2026-10-25T23:00:00Z"},
                      DayCase{"America/New_York", ymd(2026, 12, 13), "2026-12-13T05:00:00Z", "2026-12-14T05:00:00Z"},
                      // past the TZif table: the POSIX footer rule decides
                      DayCase{"Europe/Berlin", ymd(2045, 3, 26), "2045-03-25T23:00:00Z", "2045-03-26T22:00:00Z"},
                      DayCase{"Europe/Berlin", ymd(2045, 7, 1), "2045-06-30T22:00:00Z", "2045-07-01T22:00:00Z"},
                      // half-hour DST and a half-hour standard offset
                      DayCase{"Australia/Lord_Howe", ymd(2026, 10, 4), "2026-10-03T13:30:00Z", "2026-10-04T13:00:00Z"},
                      DayCase{"Asia/Kolkata", ymd(2026, 12, 13), "2026-12-12T18:30:00Z", "2026-12-13T18:30:00Z"},
                      // midnight itself skipped by DST: the day starts at 01:00 local
                      DayCase{"America/Sao_Paulo", ymd(2018, 11, 4), "2018-11-04T03:00:00Z", "2018-11-05T02:00:00Z"},
                      // Samoa skipped 2011-12-30 entirely: an empty day
                      DayCase{"Pacific/Apia", ymd(2011, 12, 30), "2011-12-30T10:00:00Z", "2011-12-30T10:00:00Z"}));

TEST(TimeZone, LocalDateFollowsTheOffset) {
    const TimeZone zurich = TimeZone::load("Europe/Zurich");
    EXPECT_EQ(zurich.local_date(utc("2026-12-12T23:30:00Z")), ymd(2026, 12, 13));
    EXPECT_EQ(zurich.local_date(utc("2026-12-12T22:30:00Z")), ymd(2026, 12, 12));
    EXPECT_EQ(zurich.offset_at(utc("2026-07-01T12:00:00Z")), hours(2));
}

TEST(TimeZone, PosixRulesNorthAndSouth) {
    const auto berlin = TimeZone::parse_posix_rule("CET-1CEST,M3.5.0,M10.5.0/3");
    EXPECT_EQ(berlin.std_offset_s, 3600);
    EXPECT_EQ(berlin.dst_offset_s, 7200);
    auto unix_s = [](const std::string& iso) { return floor<seconds>(utc(iso)).time_since_epoch().count(); };
    EXPECT_EQ(berlin.offset_at(unix_s("2050-07-01T00:00:00Z")), 7200);
    EXPECT_EQ(berlin.offset_at(unix_s("2050-12-01T00:00:00Z")), 3600);
    const auto sydney = TimeZone::parse_posix_rule("AEST-10AEDT,M10.1.0,M4.1.0/3");
    EXPECT_EQ(sydney.offset_at(unix_s("2050-01-15T00:00:00Z")), 11 * 3600);
    EXPECT_EQ(sydney.offset_at(unix_s("2050-07-15T00:00:00Z")), 10 * 3600);
    const auto quoted = TimeZone::parse_posix_rule("<+0330>-3:30");
    EXPECT_EQ(quoted.std_offset_s, 3 * 3600 + 1800);
    EXPECT_FALSE(quoted.has_dst);
    EXPECT_THROW(TimeZone::parse_posix_rule("CET-1CEST"), std::invalid_argument);
    EXPECT_THROW(TimeZone::parse_posix_rule("X1"), std::invalid_argument);
    EXPECT_THROW(TimeZone::parse_posix_rule("CET-1CEST,M13.5.0,M10.5.0"), std::invalid_argument);
}

TEST(TimeZone, RejectsUnknownZonesAndPathTricks) {
    for (const char* name : {"Mars/Olympus_Mons", "../../etc/passwd", "/etc/passwd", "Europe/../../etc/passwd", "", "Europe"}) {
        try {
            TimeZone::load(name);
            FAIL() << name;
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find("time zone"), std::string::npos) << e.what();
        }
    }
}

// A TZif whose counts are negative as signed 32-bit numbers (here charcnt = -50, which steers
// the offsets back into the header) is malformed, never read out of bounds or half-accepted.
TEST(TimeZone, RejectsTzifWithNegativeCounts) {
    const auto dir = std::filesystem::temp_directory_path() / ("skyprobe-tzif-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir / "Test");
    auto be32 = [](std::int32_t v) {
        const auto u = static_cast<std::uint32_t>(v);
        return std::string{static_cast<char>(u >> 24), static_cast<char>(u >> 16), static_cast<char>(u >> 8),
                           static_cast<char>(u)};
    };
    for (const std::array<std::int32_t, 6>& counts :
         {std::array<std::int32_t, 6>{0, 0, 0, 0, 1, -50}, std::array<std::int32_t, 6>{0, 0, -1, 0, 1, 0},
          std::array<std::int32_t, 6>{-1, 0, 0, 0, 1, 0}}) {
        std::string file = "TZif2" + std::string(15, '\0');
        for (const auto c : counts) file += be32(c);
        file += be32(3600) + std::string{'\0', '\0'};  // one ttinfo: UTC+1, not DST
        std::ofstream(dir / "Test" / "Negative", std::ios::binary) << file;
        try {
            TimeZone::load("Test/Negative", dir);
            ADD_FAILURE() << "accepted counts " << counts[2] << " " << counts[5];
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find("malformed"), std::string::npos) << e.what();
        }
    }
    std::filesystem::remove_all(dir);
}

// A version-1 TZif of `transitions_s` (each to ttinfo 0) and ttinfos of `offsets_s`.
std::string tzif_v1(const std::vector<std::int32_t>& transitions_s, const std::vector<std::int32_t>& offsets_s) {
    auto be32 = [](std::int32_t v) {
        const auto u = static_cast<std::uint32_t>(v);
        return std::string{static_cast<char>(u >> 24), static_cast<char>(u >> 16), static_cast<char>(u >> 8),
                           static_cast<char>(u)};
    };
    std::string file = "TZif" + std::string(16, '\0');
    for (const auto c : {0, 0, 0, static_cast<int>(transitions_s.size()), static_cast<int>(offsets_s.size()), 4}) {
        file += be32(c);
    }
    for (const auto t : transitions_s) file += be32(t);
    file += std::string(transitions_s.size(), '\0');
    for (const auto o : offsets_s) file += be32(o) + std::string{'\0', '\0'};
    return file + "UTC" + std::string(1, '\0');
}

// Offsets beyond RFC 8536's (-25 h, +26 h) and transition times out of order are malformed: a
// zone so far from UTC would put the site's local day days away, and lookups bisect the times.
TEST(TimeZone, RejectsTzifOffsetsOutOfRangeAndUnorderedTransitions) {
    const auto dir = std::filesystem::temp_directory_path() / ("skyprobe-tzif-range-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir / "Test");
    const auto load = [&](const std::string& file) {
        std::ofstream(dir / "Test" / "Zone", std::ios::binary | std::ios::trunc) << file;
        return TimeZone::load("Test/Zone", dir);
    };
    EXPECT_EQ(load(tzif_v1({0}, {93599})).offset_at(utc("2026-01-01T00:00:00Z")), seconds(93599));
    EXPECT_EQ(load(tzif_v1({0}, {-89999})).offset_at(utc("2026-01-01T00:00:00Z")), seconds(-89999));
    for (const auto& file : {tzif_v1({0}, {93600}), tzif_v1({0}, {-90000}), tzif_v1({0}, {2147483647}),
                             tzif_v1({100, 100}, {3600}), tzif_v1({200, 100}, {3600})}) {
        try {
            load(file);
            ADD_FAILURE() << "accepted a zone " << file.size() << " bytes long";
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find("malformed"), std::string::npos) << e.what();
        }
    }
    std::filesystem::remove_all(dir);
}

// POSIX bounds a rule's offsets to 24 hours and RFC 8536 its transition times to 167; minutes
// and seconds stay below 60.
TEST(TimeZone, PosixRulesRefuseOffsetsAndTimesOutOfRange) {
    EXPECT_EQ(TimeZone::parse_posix_rule("XXX-24:59:59").std_offset_s, 24 * 3600 + 59 * 60 + 59);
    EXPECT_EQ(TimeZone::parse_posix_rule("IST-2IDT,M3.4.4/26,M10.5.0").start.time_s, 26 * 3600);
    EXPECT_EQ(TimeZone::parse_posix_rule("XXX3YYY,M3.2.0/-167,M11.1.0/167").start.time_s, -167 * 3600);
    for (const char* rule : {"XXX-25", "XXX9999", "XXX1:60", "XXX1:00:60", "XXX-1YYY-25,M3.5.0,M10.5.0",
                             "XXX-1YYY,M3.5.0/168,M10.5.0", "XXX-1YYY,M3.5.0,M10.5.0/1:99"}) {
        EXPECT_THROW(TimeZone::parse_posix_rule(rule), std::invalid_argument) << rule;
    }
}

TEST(ParseDate, StrictCalendarDates) {
    EXPECT_EQ(parse_date("2024-02-29"), ymd(2024, 2, 29));
    for (const char* bad : {"2026-02-29", "2026-13-01", "2026-1-01", "2026-01-01T00", "20260101", "abcd-ef-gh", ""}) {
        EXPECT_THROW(parse_date(bad), std::invalid_argument) << bad;
    }
}

}  // namespace
}  // namespace skyprobe
