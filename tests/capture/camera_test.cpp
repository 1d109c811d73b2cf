#include "skyprobe/capture/camera.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace skyprobe {
namespace {

TEST(CfaPattern, NamesRoundTrip) {
    for (const char* name : {"RGGB", "BGGR", "GRBG", "GBRG"}) {
        EXPECT_EQ(CfaPattern::from_name(name).name(), name);
    }
    EXPECT_EQ(CfaPattern::from_name("rggb"), CfaPattern::rggb());
    const auto bggr = CfaPattern::from_name("BGGR");
    EXPECT_EQ(bggr.color(0, 0), CfaColor::blue);
    EXPECT_EQ(bggr.color(1, 0), CfaColor::green);
    EXPECT_EQ(bggr.color(0, 1), CfaColor::green);
    EXPECT_EQ(bggr.color(3, 5), CfaColor::red);
}

TEST(CfaPattern, RejectsNonBayerNames) {
    for (const char* bad : {"", "RGB", "RGGBX", "RRGB", "RGBG", "GGRB", "XYZW"}) {
        try {
            CfaPattern::from_name(bad);
            FAIL() << "accepted " << bad;
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find("RGGB"), std::string::npos) << "lists the allowed values";
        }
    }
}

TEST(CameraError, KindsHaveNames) {
    EXPECT_STREQ(to_string(CameraError::Kind::busy), "busy");
    EXPECT_STREQ(to_string(CameraError::Kind::timeout), "timeout");
    EXPECT_STREQ(to_string(CameraError::Kind::disconnected), "disconnected");
    EXPECT_STREQ(to_string(CameraError::Kind::setting_rejected), "setting_rejected");
    EXPECT_STREQ(to_string(CameraError::Kind::unsupported), "unsupported");
    EXPECT_STREQ(to_string(CameraError::Kind::protocol), "protocol");
    EXPECT_STREQ(to_string(CameraError::Kind::decode), "decode");
}

TEST(ShutterScale, IsTheCameraThirdStopList) {
    const auto speeds = standard_shutter_speeds_s(1.0 / 8000, 30.0);
    std::vector<std::string> printed;
    for (const double s : speeds) {
        printed.push_back(format_shutter(s));
    }
    const std::vector<std::string> expected{
        "1/8000", "1/6400", "1/5000", "1/4000", "1/3200", "1/2500", "1/2000", "1/1600", "1/1250", "1/1000", "1/800",
        "1/640",  "1/500",  "1/400",  "1/320",  "1/250",  "1/200",  "1/160",  "1/125",  "1/100",  "1/80",   "1/60",
        "1/50",   "1/40",   "1/30",   "1/25",   "1/20",   "1/15",   "1/13",   "1/10",   "1/8",    "1/6",    "1/5",
        "1/4",    "0.3",    "0.4",    "0.5",    "0.6",    "0.8",    "1",      "1.3",    "1.6",    "2",      "2.5",
        "3.2",    "4",      "5",      "6",      "8",      "10",     "13",     "15",     "20",     "25",     "30"};
    EXPECT_EQ(printed, expected);
    EXPECT_EQ(speeds.front(), 0.000125);
    EXPECT_TRUE(std::is_sorted(speeds.begin(), speeds.end()));
    // Consecutive values are about a third of a stop apart.
    for (std::size_t i = 1; i < speeds.size(); ++i) {
        const double stops = std::log2(speeds[i] / speeds[i - 1]);
        EXPECT_GT(stops, 0.2) << printed[i];
        EXPECT_LT(stops, 0.5) << printed[i];
    }
}

TEST(ShutterScale, RangeIsInclusiveAndValidated) {
    const auto speeds = standard_shutter_speeds_s(1.0 / 1000, 1.0);
    EXPECT_EQ(format_shutter(speeds.front()), "1/1000");
    EXPECT_EQ(format_shutter(speeds.back()), "1");
    EXPECT_THROW(standard_shutter_speeds_s(0.0, 1.0), std::invalid_argument);
    EXPECT_THROW(standard_shutter_speeds_s(2.0, 1.0), std::invalid_argument);
    EXPECT_THROW(standard_shutter_speeds_s(100.0, 200.0), std::invalid_argument);
}

TEST(ApertureScale, IsTheLensThirdStopList) {
    const auto f = standard_f_numbers(2.8, 22);
    const std::vector<double> expected{2.8, 3.2, 3.5, 4, 4.5, 5, 5.6, 6.3, 7.1, 8, 9, 10, 11, 13, 14, 16, 18, 20, 22};
    EXPECT_EQ(f, expected);
    EXPECT_THROW(standard_f_numbers(8, 4), std::invalid_argument);
    EXPECT_THROW(standard_f_numbers(-1, 4), std::invalid_argument);
}

TEST(Shutter, FormatsAndParsesAsCamerasPrint) {
    EXPECT_EQ(parse_shutter("1/8000"), 0.000125);
    EXPECT_EQ(parse_shutter("0.3"), 0.3);
    EXPECT_EQ(parse_shutter("2"), 2.0);
    EXPECT_EQ(parse_shutter("30"), 30.0);
    EXPECT_EQ(parse_shutter("1/30s"), 1.0 / 30);
    for (const double s : standard_shutter_speeds_s(1.0 / 8000, 30.0)) {
        EXPECT_EQ(parse_shutter(format_shutter(s)), s) << format_shutter(s);
    }
    // Off-scale values still print in the camera's style.
    EXPECT_EQ(format_shutter(1.0 / 32), "1/32");
    EXPECT_EQ(format_shutter(0.123), "0.123");
    EXPECT_EQ(format_shutter(60.0), "60");
    // A value that lost precision through a float or an EXIF rational is still the nominal one.
    EXPECT_EQ(format_shutter(static_cast<float>(1.0 / 8000)), "1/8000");
}

TEST(Shutter, RejectsBadText) {
    for (const char* bad : {"", "/", "1/", "/8000", "1/0", "0", "-1", "abc", "1/8000x", "1//8000", "nan", "inf"}) {
        try {
            parse_shutter(bad);
            FAIL() << "accepted '" << bad << "'";
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find(std::string("'") + bad + "'"), std::string::npos) << e.what();
        }
    }
    EXPECT_THROW(format_shutter(0.0), std::invalid_argument);
    EXPECT_THROW(format_shutter(-1.0), std::invalid_argument);
}

TEST(Snap, PicksTheNearestValueInStops) {
    CameraCapabilities caps;
    caps.shutter_speeds_s = standard_shutter_speeds_s(1.0 / 8000, 30.0);
    caps.f_numbers = standard_f_numbers(4, 16);

    const auto exact = snap_shutter(caps, 1.0 / 8000);
    EXPECT_EQ(exact.value, 0.000125);
    EXPECT_EQ(exact.error_stops, 0.0);

    // The paper's 1/32 s is the camera's 1/30 s, a tenth of a stop longer.
    const auto paper = snap_shutter(caps, 1.0 / 32);
    EXPECT_EQ(format_shutter(paper.value), "1/30");
    EXPECT_NEAR(paper.error_stops, std::log2(32.0 / 30.0), 1e-12);

    // Beyond the scale, it clamps and reports how far off it is.
    const auto too_long = snap_shutter(caps, 120.0);
    EXPECT_EQ(too_long.value, 30.0);
    EXPECT_NEAR(too_long.error_stops, -2.0, 1e-12);

    const auto f = snap_f_number(caps, 5.0);
    EXPECT_EQ(f.value, 5.0);
    const auto f_between = snap_f_number(caps, 14.9);
    EXPECT_EQ(f_between.value, 14.0);  // log2(14.9/14) < log2(16/14.9)
    EXPECT_NEAR(f_between.error_stops, std::log2(14.0 / 14.9), 1e-12);
    EXPECT_EQ(snap_f_number(caps, 15.0).value, 16.0);  // log2(16/15) < log2(15/14)

    EXPECT_THROW(snap_shutter(caps, 0.0), std::invalid_argument);
    EXPECT_THROW(snap_shutter(CameraCapabilities{}, 1.0), std::invalid_argument);
}

TEST(Exposure, FactorFollowsTheReciprocityLaw) {
    // Table 3.1: each frame is 3 stops (8x) apart; f/4 1/32 s vs f/16 1/8000 s.
    const ExposureSettings a{16.0, 1.0 / 8000, 100};
    const ExposureSettings b{16.0, 1.0 / 1000, 100};
    EXPECT_NEAR(exposure_factor(b) / exposure_factor(a), 8.0, 1e-12);
    const ExposureSettings c{4.0, 1.0, 100};
    EXPECT_NEAR(exposure_factor(c), 1.0 / 16.0, 1e-15);
    const ExposureSettings d{4.0, 1.0, 200};
    EXPECT_NEAR(exposure_factor(d) / exposure_factor(c), 2.0, 1e-12);
}

}  // namespace
}  // namespace skyprobe
