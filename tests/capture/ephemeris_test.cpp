#include "skyprobe/capture/ephemeris.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace skyprobe {
namespace {

using namespace std::chrono_literals;

// NREL SPA (Reda & Andreas 2004, Table A4.1): Golden, Colorado.
const Site kGolden{39.742476, -105.1786, 1830.14};
const Site kTromso{69.65, 18.96, 0.0};

double azimuth_difference_deg(double a, double b) { return std::remainder(a - b, 360.0); }

TEST(Ephemeris, MatchesTheNrelSpaExample) {
    // 2003-10-17 12:30:30 local at UTC-7.
    const auto sun = sun_position(kGolden, parse_iso8601("2003-10-17T12:30:30-07:00"));
    // SPA's topocentric elevation without refraction (e0) and its azimuth.
    EXPECT_NEAR(sun.elevation_deg, 39.872046, 0.01);
    EXPECT_NEAR(azimuth_difference_deg(sun.azimuth_deg, 194.34024), 0.0, 0.01);
    // SPA's topocentric zenith angle with refraction is 50.11162° at 820 mbar and 11 °C; our
    // standard atmosphere at 1830 m (~813 hPa, 10 °C) differs in refraction by ~1e-4°.
    EXPECT_NEAR(90.0 - sun.apparent_elevation_deg, 50.11162, 0.01);
    EXPECT_GT(sun.apparent_elevation_deg, sun.elevation_deg);
    EXPECT_NEAR(sun.distance_au, 0.9965, 0.001);
    // The values are much closer than the 0.01° the simulator promises.
    EXPECT_NEAR(sun.elevation_deg, 39.872046, 0.002);
    EXPECT_NEAR(azimuth_difference_deg(sun.azimuth_deg, 194.34024), 0.0, 0.002);
}

TEST(Ephemeris, MatchesSpaTheNextDay) {
    // SPA output for the following day, as pvlib's test suite tabulates it.
    const auto sun = sun_position(kGolden, parse_iso8601("2003-10-18T12:30:30-07:00"));
    EXPECT_NEAR(sun.elevation_deg, 39.505196, 0.01);
    EXPECT_NEAR(azimuth_difference_deg(sun.azimuth_deg, 194.311132), 0.0, 0.01);
    EXPECT_NEAR(90.0 - sun.apparent_elevation_deg, 50.478260, 0.01);
}

TEST(Ephemeris, MatchesNrelSpaSunriseAndSunset) {
    // NREL SPA web calculator rise/set for Golden (geometric centre at -0.8333°), as tabulated in
    // pvlib's tests. SPA reports the events of the UT day, so its "2015-08-02 19:13:58 MST" sunset
    // is 02:13:58 UTC on 2015-08-02, i.e. the evening of August 1 local time.
    const auto check = [&](const char* from, bool rising, const char* expected) {
        const auto t = next_sun_crossing(kGolden, parse_iso8601(from), -0.8333, rising);
        ASSERT_TRUE(t) << from;
        EXPECT_LT(std::chrono::abs(*t - parse_iso8601(expected)), 10s)
            << from << ": got " << format_iso8601_utc(*t) << ", expected " << expected;
    };
    check("2015-01-02T00:00:00-07:00", true, "2015-01-02T07:21:55-07:00");
    check("2015-01-02T00:00:00-07:00", false, "2015-01-02T16:47:43-07:00");
    check("2015-08-02T00:00:00-07:00", true, "2015-08-02T05:00:27-07:00");
    check("2015-08-02T00:00:00Z", false, "2015-08-02T02:13:58Z");
}

TEST(Ephemeris, CrossingIsBisectedToASecond) {
    const auto from = parse_iso8601("2026-12-13T00:00:00Z");
    const auto rise = next_sun_crossing(kGolden, from, 0.0, true);
    ASSERT_TRUE(rise);
    EXPECT_GT(*rise, from);
    EXPECT_GE(sun_position(kGolden, *rise).elevation_deg, 0.0);
    EXPECT_LT(sun_position(kGolden, *rise - 1s).elevation_deg, 0.0);
    EXPECT_NEAR(sun_position(kGolden, *rise).elevation_deg, 0.0, 0.005);
    // The sunset follows the sunrise the same day; rising again about a day later.
    const auto set = next_sun_crossing(kGolden, *rise, 0.0, false);
    ASSERT_TRUE(set);
    EXPECT_GT(*set - *rise, 8h);
    EXPECT_LT(*set - *rise, 11h);
    const auto next_rise = next_sun_crossing(kGolden, *rise + 1min, 0.0, true);
    ASSERT_TRUE(next_rise);
    EXPECT_NEAR(duration_to_seconds(*next_rise - *rise), 86400.0, 120.0);
}

TEST(Ephemeris, PolesSeeTheSunAtItsDeclination) {
    // At the June solstice the sun's declination is +23.44°: the North Pole sees it 23.44° up
    // all day, the South Pole 23.44° down.
    for (const auto* when : {"2024-06-20T20:51:00Z", "2024-06-21T08:51:00Z"}) {
        const auto t = parse_iso8601(when);
        EXPECT_NEAR(sun_position({90.0, 0.0, 0.0}, t).elevation_deg, 23.44, 0.01) << when;
        EXPECT_NEAR(sun_position({-90.0, 0.0, 0.0}, t).elevation_deg, -23.44, 0.01) << when;
    }
    // At the pole the longitude changes the azimuth but not the elevation.
    const auto t = parse_iso8601("2024-06-21T00:00:00Z");
    EXPECT_NEAR(sun_position({90.0, 0.0, 0.0}, t).elevation_deg, sun_position({90.0, 123.0, 0.0}, t).elevation_deg,
                1e-6);
}

TEST(Ephemeris, DateLineLongitudesAgree) {
    const auto t = parse_iso8601("2026-03-20T23:30:00Z");
    const auto east = sun_position({-17.7, 180.0, 0.0}, t);
    const auto west = sun_position({-17.7, -180.0, 0.0}, t);
    EXPECT_NEAR(east.elevation_deg, west.elevation_deg, 1e-9);
    EXPECT_NEAR(azimuth_difference_deg(east.azimuth_deg, west.azimuth_deg), 0.0, 1e-9);
    // Sites a tenth of a degree either side of the line see nearly the same sky, and the
    // sunrise search runs across the UTC day boundary there (local morning is UTC evening).
    const auto a = sun_position({-17.7, 179.95, 0.0}, t);
    const auto b = sun_position({-17.7, -179.95, 0.0}, t);
    EXPECT_NEAR(a.elevation_deg, b.elevation_deg, 0.1);
    // 179.95°E lies west of the line, -179.95° (179.95°W) east of it.
    const auto from = parse_iso8601("2026-03-20T12:00:00Z");
    const auto rise_west_of_line = next_sun_crossing({-17.7, 179.95, 0.0}, from, 0.0, true);
    const auto rise_east_of_line = next_sun_crossing({-17.7, -179.95, 0.0}, from, 0.0, true);
    ASSERT_TRUE(rise_west_of_line && rise_east_of_line);
    // 0.1° of longitude is 24 s of rotation; the eastern site sees the sun first.
    EXPECT_NEAR(duration_to_seconds(*rise_west_of_line - *rise_east_of_line), 24.0, 5.0);
    // Local sunrise about 06:00 at UTC+12 is about 18:00 UTC the day before.
    const auto utc_hour = std::chrono::floor<std::chrono::hours>(
        *rise_west_of_line - std::chrono::floor<std::chrono::days>(*rise_west_of_line));
    EXPECT_EQ(utc_hour.count(), 18);
}

TEST(Ephemeris, LeapDay) {
    const Site greenwich{51.4769, 0.0, 0.0};
    const auto leap_noon = sun_position(greenwich, parse_iso8601("2024-02-29T12:00:00Z"));
    const auto before = sun_position(greenwich, parse_iso8601("2024-02-28T12:00:00Z"));
    const auto after = sun_position(greenwich, parse_iso8601("2024-03-01T12:00:00Z"));
    // The sun climbs ~0.38°/day in late February; the leap day sits half way.
    EXPECT_GT(leap_noon.elevation_deg, before.elevation_deg + 0.3);
    EXPECT_LT(leap_noon.elevation_deg, after.elevation_deg - 0.3);
    EXPECT_NEAR(leap_noon.elevation_deg, (before.elevation_deg + after.elevation_deg) / 2.0, 0.01);
    const auto rise = next_sun_crossing(greenwich, parse_iso8601("2024-02-28T12:00:00Z"), -0.8333, true);
    ASSERT_TRUE(rise);
    EXPECT_EQ(format_iso8601_utc(*rise).substr(0, 13), "2024-02-29T06");
}

TEST(Ephemeris, PolarDayAndPolarNight) {
    // Tromsø in late June: the sun does not set within two days.
    const auto june = parse_iso8601("2026-06-24T00:00:00Z");
    EXPECT_FALSE(next_sun_crossing(kTromso, june, -0.8333, false));
    EXPECT_FALSE(next_sun_crossing(kTromso, june, -0.8333, true));
    EXPECT_GT(sun_position(kTromso, parse_iso8601("2026-06-24T23:00:00Z")).elevation_deg, 0.0);
    // Tromsø in December: no sunrise, but civil twilight (-6°) still comes and goes around noon.
    const auto december = parse_iso8601("2026-12-15T00:00:00Z");
    EXPECT_FALSE(next_sun_crossing(kTromso, december, -0.8333, true));
    const auto dawn = next_sun_crossing(kTromso, december, -6.0, true);
    const auto dusk = next_sun_crossing(kTromso, december, -6.0, false);
    ASSERT_TRUE(dawn && dusk);
    EXPECT_LT(*dawn, *dusk);
    EXPECT_LT(*dusk - *dawn, 6h);
    // Local noon at 18.96°E is near 10:45 UTC.
    const auto middle = *dawn + (*dusk - *dawn) / 2;
    EXPECT_NEAR(duration_to_seconds(middle - parse_iso8601("2026-12-15T10:45:00Z")), 0.0, 20.0 * 60.0);
}

TEST(Ephemeris, FindsAGrazingSunrise) {
    // Near the end of polar night the sun peaks barely above a threshold for a few minutes,
    // shorter than the search step. Put the threshold 0.0005° under the day's peak (above it
    // for about three minutes) and the search must still find the rising and the setting.
    const auto noon = parse_iso8601("2026-11-25T10:45:00Z");
    double peak_deg = -90.0;
    UtcTime peak_time = noon;
    for (auto t = noon - 90min; t <= noon + 90min; t += 10s) {
        const double el = sun_position(kTromso, t).elevation_deg;
        if (el > peak_deg) {
            peak_deg = el;
            peak_time = t;
        }
    }
    const double threshold = peak_deg - 0.0005;
    // Start the search at several phases of its 5-minute grid so some grids straddle the peak.
    for (int offset_s = 0; offset_s < 300; offset_s += 30) {
        const auto from = peak_time - 3h + std::chrono::seconds(offset_s);
        const auto rise = next_sun_crossing(kTromso, from, threshold, true, 6h);
        const auto set = next_sun_crossing(kTromso, from, threshold, false, 6h);
        ASSERT_TRUE(rise) << "offset " << offset_s << " s, peak " << peak_deg << " at "
                          << format_iso8601_utc(peak_time);
        ASSERT_TRUE(set) << "offset " << offset_s << " s";
        EXPECT_LT(*rise, peak_time + 10s);
        EXPECT_GT(*set, peak_time - 10s);
        EXPECT_LT(*set - *rise, 10min);
        EXPECT_GE(sun_position(kTromso, *rise).elevation_deg, threshold);
    }
    const auto from = parse_iso8601("2026-11-25T00:00:00Z");
    // A threshold above the peak is never reached that day.
    EXPECT_FALSE(next_sun_crossing(kTromso, from, peak_deg + 0.01, true, 20h));
}

TEST(Ephemeris, RejectsInvalidSitesAndSearches) {
    const auto t = parse_iso8601("2026-12-13T12:00:00Z");
    EXPECT_THROW(sun_position({90.5, 0.0, 0.0}, t), std::invalid_argument);
    EXPECT_THROW(sun_position({-91.0, 0.0, 0.0}, t), std::invalid_argument);
    EXPECT_THROW(sun_position({0.0, 180.1, 0.0}, t), std::invalid_argument);
    EXPECT_THROW(sun_position({0.0, -181.0, 0.0}, t), std::invalid_argument);
    EXPECT_THROW(sun_position({std::nan(""), 0.0, 0.0}, t), std::invalid_argument);
    EXPECT_THROW(sun_position({0.0, 0.0, 1e6}, t), std::invalid_argument);
    try {
        sun_position({123.0, 0.0, 0.0}, t);
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("latitude"), std::string::npos) << e.what();
    }
    EXPECT_THROW(next_sun_crossing({0.0, 0.0, 0.0}, t, 95.0, true), std::invalid_argument);
    EXPECT_THROW(next_sun_crossing({0.0, 0.0, 0.0}, t, 0.0, true, -1h), std::invalid_argument);
    EXPECT_THROW(next_sun_crossing({95.0, 0.0, 0.0}, t, 0.0, true), std::invalid_argument);
}

TEST(Ephemeris, AzimuthRunsFromNorthThroughEast) {
    // Morning sun is in the east, evening sun in the west, noon sun south (northern mid-latitude).
    const Site site{48.0, 11.0, 500.0};
    const auto morning = sun_position(site, parse_iso8601("2026-06-21T06:00:00+02:00"));
    const auto noon = sun_position(site, parse_iso8601("2026-06-21T13:16:00+02:00"));
    const auto evening = sun_position(site, parse_iso8601("2026-06-21T20:00:00+02:00"));
    EXPECT_GT(morning.azimuth_deg, 45.0);
    EXPECT_LT(morning.azimuth_deg, 90.0);
    EXPECT_NEAR(noon.azimuth_deg, 180.0, 5.0);
    EXPECT_GT(evening.azimuth_deg, 270.0);
    EXPECT_LT(evening.azimuth_deg, 315.0);
    EXPECT_NEAR(noon.elevation_deg, 90.0 - 48.0 + 23.44, 0.2);
    EXPECT_GE(noon.azimuth_deg, 0.0);
    EXPECT_LT(noon.azimuth_deg, 360.0);
}

}  // namespace
}  // namespace skyprobe
