#include "skyprobe/capture/calibration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include <nlohmann/json.hpp>

namespace skyprobe {
namespace {

Calibration sample_calibration() {
    Calibration c;
    c.id = "test-rig";
    c.width_px = 640;
    c.height_px = 480;
    c.fisheye = {320.0, 240.0, 230.0, 0.0};
    c.vignetting = {{4.0, {1.0, 0.0, -0.35}}, {16.0, {1.0, 0.0, -0.05}}};
    c.nd_correction = {900, 10, 0, 5, 1000, 5, 0, 20, 1150};
    c.nd_transmission = 0.001;
    c.camera_to_rgb_cd_m2 = {1.7, -0.5, -0.2, -0.2, 1.5, -0.3, 0.0, -0.4, 1.4};
    c.noise = {2.5, 3.0};
    return c;
}

std::string error_of(const nlohmann::json& j) {
    try {
        calibration_from_json(j);
    } catch (const std::invalid_argument& e) {
        return e.what();
    }
    return "";
}

std::filesystem::path temp_dir() {
    const auto dir = std::filesystem::temp_directory_path() /
                     ("skyprobe_calibration_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
                      "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

TEST(Matrix, MultiplyAndInvert) {
    const Matrix3 m{2, 1, 0, 0, 3, 1, 1, 0, 4};
    const Matrix3 identity{1, 0, 0, 0, 1, 0, 0, 0, 1};
    const auto product = multiply(m, invert(m));
    for (std::size_t i = 0; i < 9; ++i) {
        EXPECT_NEAR(product[i], identity[i], 1e-14);
    }
    const Rgb v = multiply(m, Rgb{1, 2, 3});
    EXPECT_EQ(v, (Rgb{4, 9, 13}));
    EXPECT_THROW(invert(Matrix3{1, 2, 3, 2, 4, 6, 0, 0, 1}), std::domain_error);
    EXPECT_THROW(invert(Matrix3{}), std::domain_error);
    // Big but well-conditioned (the ND correction) is fine.
    EXPECT_NO_THROW(invert(Matrix3{1000, 0, 0, 0, 1000, 0, 0, 0, 1000}));
    EXPECT_NO_THROW(invert(Matrix3{1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6}));
}

TEST(SkyDirection, UnitVectorConvention) {
    auto v = to_unit_vector({90.0, 0.0});  // east on the horizon
    EXPECT_NEAR(v[0], 1.0, 1e-15);
    EXPECT_NEAR(v[1], 0.0, 1e-15);
    EXPECT_NEAR(v[2], 0.0, 1e-15);
    v = to_unit_vector({0.0, 0.0});  // north
    EXPECT_NEAR(v[1], 1.0, 1e-15);
    v = to_unit_vector({123.0, 90.0});  // zenith
    EXPECT_NEAR(v[2], 1.0, 1e-15);
    for (double az = 0.5; az < 360.0; az += 17.3) {
        for (double el = -80.0; el <= 89.0; el += 13.7) {
            const auto d = from_unit_vector(to_unit_vector({az, el}));
            EXPECT_NEAR(d.azimuth_deg, az, 1e-9);
            EXPECT_NEAR(d.elevation_deg, el, 1e-9);
        }
    }
    EXPECT_THROW(from_unit_vector({0, 0, 0}), std::domain_error);
}

TEST(SkyDirection, AngularDistance) {
    EXPECT_NEAR(angular_distance_deg({0, 0}, {90, 0}), 90.0, 1e-12);
    EXPECT_NEAR(angular_distance_deg({10, 90}, {200, 0}), 90.0, 1e-12);
    EXPECT_NEAR(angular_distance_deg({359.9, 0}, {0.1, 0}), 0.2, 1e-9);
    // Small angles stay accurate (the sun disc is 0.53°).
    EXPECT_NEAR(angular_distance_deg({180, 45}, {180, 45.0001}), 0.0001, 1e-12);
}

TEST(Fisheye, NorthIsUpAndEastIsLeft) {
    const auto c = sample_calibration();
    const auto north = c.pixel_of_direction({0.0, 0.0});
    ASSERT_TRUE(north);
    EXPECT_NEAR((*north)[0], 320.0, 1e-9);
    EXPECT_NEAR((*north)[1], 240.0 - 230.0, 1e-9);
    const auto east = c.pixel_of_direction({90.0, 0.0});
    ASSERT_TRUE(east);
    EXPECT_NEAR((*east)[0], 320.0 - 230.0, 1e-9);
    EXPECT_NEAR((*east)[1], 240.0, 1e-9);
    // Equidistant: 45° elevation lands half way out.
    const auto south45 = c.pixel_of_direction({180.0, 45.0});
    ASSERT_TRUE(south45);
    EXPECT_NEAR((*south45)[1], 240.0 + 115.0, 1e-9);
    EXPECT_FALSE(c.pixel_of_direction({0.0, -1.0}));

    auto rotated = c;
    rotated.fisheye.north_azimuth_deg = 90.0;  // east is now at the top
    const auto top = rotated.pixel_of_direction({90.0, 0.0});
    ASSERT_TRUE(top);
    EXPECT_NEAR((*top)[0], 320.0, 1e-9);
    EXPECT_NEAR((*top)[1], 10.0, 1e-9);
}

TEST(Fisheye, PixelAndDirectionAreExactInverses) {
    auto c = sample_calibration();
    c.fisheye.north_azimuth_deg = 37.5;
    int inside = 0;
    for (int y = 0; y < c.height_px; y += 7) {
        for (int x = 0; x < c.width_px; x += 5) {
            const auto d = c.direction_of_pixel(x, y);
            const double r = std::hypot(x + 0.5 - 320.0, y + 0.5 - 240.0);
            ASSERT_EQ(d.has_value(), r <= 230.0) << x << "," << y;
            if (!d) {
                continue;
            }
            ++inside;
            const auto p = c.pixel_of_direction(*d);
            ASSERT_TRUE(p);
            EXPECT_NEAR((*p)[0], x + 0.5, 1e-9);
            EXPECT_NEAR((*p)[1], y + 0.5, 1e-9);
        }
    }
    EXPECT_GT(inside, 4000);
    for (double az = 0.0; az < 360.0; az += 11.0) {
        for (double el = 0.0; el < 90.0; el += 7.0) {
            const auto p = c.pixel_of_direction({az, el});
            ASSERT_TRUE(p);
            const auto d = c.direction_of_pixel((*p)[0] - 0.5, (*p)[1] - 0.5);
            ASSERT_TRUE(d);
            EXPECT_NEAR(angular_distance_deg(*d, {az, el}), 0.0, 1e-9);
        }
    }
}

TEST(Fisheye, IsSkyHonoursCircleFrameAndHorizonMask) {
    auto c = sample_calibration();
    EXPECT_TRUE(c.is_sky({0.0, 90.0}));
    EXPECT_TRUE(c.is_sky({45.0, 0.5}));
    EXPECT_FALSE(c.is_sky({45.0, -0.5}));
    // A circle larger than the frame: directions imaged off the sensor are not sky.
    c.fisheye.radius_px = 400.0;
    EXPECT_FALSE(c.is_sky({0.0, 30.0}));  // north, above the top edge
    EXPECT_TRUE(c.is_sky({90.0, 30.0}));  // east, inside the wide frame
    c.fisheye.radius_px = 230.0;

    c.horizon_min_elevation_deg.assign(360, 0.0);
    c.horizon_min_elevation_deg[100] = 20.0;  // a building at 100° azimuth
    EXPECT_FALSE(c.is_sky({100.0, 19.0}));
    EXPECT_TRUE(c.is_sky({100.0, 21.0}));
    // Interpolated per degree: half way between 100° (20°) and 101° (0°) the mask is 10°.
    EXPECT_FALSE(c.is_sky({100.5, 9.0}));
    EXPECT_TRUE(c.is_sky({100.5, 11.0}));
    // Wraps from 359° to 0°.
    c.horizon_min_elevation_deg[359] = 30.0;
    EXPECT_FALSE(c.is_sky({359.5, 14.0}));
    EXPECT_TRUE(c.is_sky({359.5, 16.0}));
}

TEST(Fisheye, PixelSolidAnglesSumToAHemisphere) {
    Calibration c = sample_calibration();
    c.width_px = c.height_px = 3001;
    c.fisheye = {1500.5, 1500.5, 1500.0, 0.0};
    double total_sr = 0.0;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const double r = std::hypot(x + 0.5 - c.fisheye.center_x_px, y + 0.5 - c.fisheye.center_y_px);
            if (r <= c.fisheye.radius_px) {
                total_sr += c.pixel_solid_angle_sr(r / c.fisheye.radius_px);
            }
        }
    }
    EXPECT_NEAR(total_sr / (2.0 * std::numbers::pi), 1.0, 1e-4);
    EXPECT_NEAR(c.pixel_solid_angle_sr(0.0), std::pow(std::numbers::pi / 2.0 / 1500.0, 2), 1e-20);
    EXPECT_THROW(c.pixel_solid_angle_sr(-0.1), std::invalid_argument);
    EXPECT_THROW(c.pixel_solid_angle_sr(std::nan("")), std::invalid_argument);
}

TEST(Vignetting, ExactAndLogInterpolated) {
    const auto c = sample_calibration();
    EXPECT_DOUBLE_EQ(c.vignetting_at(4.0, 0.0), 1.0);
    EXPECT_DOUBLE_EQ(c.vignetting_at(4.0, 1.0), 0.65);
    EXPECT_DOUBLE_EQ(c.vignetting_at(16.0, 1.0), 0.95);
    // f/8 is half way between f/4 and f/16 in log N (two stops each side).
    EXPECT_NEAR(c.vignetting_at(8.0, 1.0), 0.80, 1e-12);
    // Clamped at the ends.
    EXPECT_DOUBLE_EQ(c.vignetting_at(2.8, 1.0), 0.65);
    EXPECT_DOUBLE_EQ(c.vignetting_at(22.0, 1.0), 0.95);
    Calibration none = c;
    none.vignetting.clear();
    EXPECT_THROW(none.vignetting_at(4.0, 0.5), std::invalid_argument);
    EXPECT_DOUBLE_EQ((VignettingPolynomial{4.0, {1.0, 0.5, 0.25}}.evaluate(2.0)), 3.0);
}

TEST(Calibration, LuminanceAndNoise) {
    const auto c = sample_calibration();
    EXPECT_NEAR(c.luminance_cd_m2({1.0, 1.0, 1.0}), 1.0, 1e-12);
    EXPECT_NEAR(c.luminance_cd_m2({0.0, 100.0, 0.0}), 71.52, 1e-9);
    EXPECT_NEAR(c.noise.variance_dn2(100.0), 100.0 / 2.5 + 9.0, 1e-12);
    EXPECT_NEAR(c.noise.variance_dn2(-5.0), 9.0, 1e-12);
}

TEST(Calibration, JsonRoundTrip) {
    auto c = sample_calibration();
    c.horizon_min_elevation_deg.assign(360, 2.0);
    const auto j = to_json(c);
    EXPECT_EQ(j["fisheye"]["projection"], "equidistant");
    EXPECT_EQ(j["nd_filter"]["correction_matrix"].size(), 9u);
    const auto back = calibration_from_json(j);
    EXPECT_EQ(back.id, c.id);
    EXPECT_EQ(back.width_px, c.width_px);
    EXPECT_EQ(back.fisheye.radius_px, c.fisheye.radius_px);
    EXPECT_EQ(back.vignetting.size(), 2u);
    EXPECT_EQ(back.vignetting[0].coefficients, c.vignetting[0].coefficients);
    EXPECT_EQ(back.nd_correction, c.nd_correction);
    EXPECT_EQ(back.nd_transmission, c.nd_transmission);
    EXPECT_EQ(back.camera_to_rgb_cd_m2, c.camera_to_rgb_cd_m2);
    EXPECT_EQ(back.luminance_weights, c.luminance_weights);
    EXPECT_EQ(back.noise.gain_electrons_per_dn, c.noise.gain_electrons_per_dn);
    EXPECT_EQ(back.horizon_min_elevation_deg, c.horizon_min_elevation_deg);
    EXPECT_EQ(to_json(back), j);
    // The mask is optional.
    EXPECT_FALSE(to_json(sample_calibration()).contains("horizon_min_elevation_deg"));
}

TEST(Calibration, JsonErrorsNameTheKeyPath) {
    const auto good = to_json(sample_calibration());
    auto j = good;
    j["fisheye"].erase("radius_px");
    EXPECT_NE(error_of(j).find("fisheye.radius_px"), std::string::npos) << error_of(j);
    j = good;
    j["fisheye"]["radius_px"] = "big";
    EXPECT_NE(error_of(j).find("fisheye.radius_px"), std::string::npos) << error_of(j);
    j = good;
    j["vignetting"][1]["coefficients"][2] = "x";
    EXPECT_NE(error_of(j).find("vignetting[1].coefficients[2]"), std::string::npos) << error_of(j);
    j = good;
    j["nd_filter"]["correction_matrix"].erase(8);
    EXPECT_NE(error_of(j).find("nd_filter.correction_matrix"), std::string::npos) << error_of(j);
    j = good;
    j["fisheye"]["projection"] = "stereographic";
    EXPECT_NE(error_of(j).find("fisheye.projection"), std::string::npos) << error_of(j);
    EXPECT_NE(error_of(j).find("equidistant"), std::string::npos) << error_of(j);
    j = good;
    j["noise"]["read_noise_dn"] = -1.0;
    EXPECT_NE(error_of(j).find("noise.read_noise_dn"), std::string::npos) << error_of(j);
    j = good;
    j["horizon_min_elevation_deg"] = std::vector<double>(359, 0.0);
    EXPECT_NE(error_of(j).find("horizon_min_elevation_deg"), std::string::npos) << error_of(j);
    j = good;
    j["width_px"] = 0;
    EXPECT_NE(error_of(j).find("width_px"), std::string::npos) << error_of(j);
    j = good;
    j["vignetting"][0]["coefficients"][0] = 0.9;
    EXPECT_NE(error_of(j).find("vignetting[0].coefficients[0]"), std::string::npos) << error_of(j);
    EXPECT_NE(error_of(nlohmann::json::array()).find("(root)"), std::string::npos);
}

TEST(Calibration, UnknownKeysAreErrors) {
    auto j = to_json(sample_calibration());
    j["fisheye"]["radius"] = 12.0;
    EXPECT_NE(error_of(j).find("fisheye.radius"), std::string::npos) << error_of(j);
    j = to_json(sample_calibration());
    j["vignettes"] = nlohmann::json::array();
    EXPECT_NE(error_of(j).find("'vignettes'"), std::string::npos) << error_of(j);
    j = to_json(sample_calibration());
    j["vignetting"][0]["fnumber"] = 4;
    EXPECT_NE(error_of(j).find("vignetting[0].fnumber"), std::string::npos) << error_of(j);
}

TEST(Calibration, SaveAndLoadFile) {
    const auto dir = temp_dir();
    const auto path = dir / "calibration.json";
    const auto c = sample_calibration();
    save_calibration(c, path);
    EXPECT_EQ(to_json(load_calibration(path)), to_json(c));
    // Overwrite in place; no temporary files are left behind.
    auto changed = c;
    changed.id = "second";
    save_calibration(changed, path);
    EXPECT_EQ(load_calibration(path).id, "second");
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), std::filesystem::directory_iterator{}), 1);
    std::filesystem::remove_all(dir);
}

TEST(Calibration, LoadErrorsNameTheFile) {
    const auto dir = temp_dir();
    const auto missing = dir / "missing.json";
    try {
        load_calibration(missing);
        FAIL();
    } catch (const std::exception& e) {
        EXPECT_NE(std::string(e.what()).find(missing.string()), std::string::npos) << e.what();
    }
    const auto broken = dir / "broken.json";
    std::ofstream(broken) << "{ not json";
    try {
        load_calibration(broken);
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(broken.string()), std::string::npos) << e.what();
    }
    const auto wrong = dir / "wrong.json";
    auto j = to_json(sample_calibration());
    j.erase("noise");
    std::ofstream(wrong) << j.dump();
    try {
        load_calibration(wrong);
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(wrong.string()), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("noise"), std::string::npos) << e.what();
    }
    EXPECT_THROW(save_calibration(sample_calibration(), dir / "no" / "such" / "dir.json"), std::runtime_error);
    std::filesystem::remove_all(dir);
}

TEST(Calibration, AKeyGivenTwiceInTheFileIsAnErrorNamingIt) {
    const auto dir = temp_dir();
    const auto twice = dir / "twice.json";
    std::string text = to_json(sample_calibration()).dump(2);
    // A second "id" at the end of the top-level object.
    text.insert(text.rfind('}'), ",\n  \"id\": \"other\"\n");
    std::ofstream(twice) << text;
    try {
        load_calibration(twice);
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(twice.string()), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("'id': appears more than once"), std::string::npos) << e.what();
    }
    const auto broken = dir / "broken.json";
    std::ofstream(broken) << "{\n  \"id\": \"x\",\n  oops\n}";
    try {
        load_calibration(broken);
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
    }
    std::filesystem::remove_all(dir);
}

TEST(NoiseModel, PerIsoEntriesRoundTripAndUnmeasuredIsosScaleFromTheNearest) {
    Calibration c = sample_calibration();
    c.noise.per_iso = {{400, 0.7, 4.0}, {1600, 0.16, 9.0}};
    const Calibration back = calibration_from_json(to_json(c));
    ASSERT_EQ(back.noise.per_iso.size(), 2u);
    EXPECT_EQ(back.noise.per_iso[1].iso, 1600);
    EXPECT_DOUBLE_EQ(back.noise.per_iso[1].read_noise_dn, 9.0);
    EXPECT_EQ(to_json(back), to_json(c));
    // Measured: as measured.
    EXPECT_DOUBLE_EQ(c.noise.at_iso(1600).gain_electrons_per_dn, 0.16);
    EXPECT_DOUBLE_EQ(c.noise.at_iso(1600).read_noise_dn, 9.0);
    EXPECT_DOUBLE_EQ(c.noise.at_iso(100).gain_electrons_per_dn, 2.5);
    // ISO 3200 from 1600 (the nearest): half the electrons per DN, the same read noise in DN.
    EXPECT_DOUBLE_EQ(c.noise.at_iso(3200).gain_electrons_per_dn, 0.08);
    EXPECT_DOUBLE_EQ(c.noise.at_iso(3200).read_noise_dn, 9.0);
    // ISO 141 from the reference ISO 100 (half a stop away; 400 is one and a half).
    EXPECT_DOUBLE_EQ(c.noise.at_iso(141).gain_electrons_per_dn, 2.5 * 100.0 / 141.0);
    // Without per-ISO entries every ISO scales from the reference.
    EXPECT_DOUBLE_EQ(sample_calibration().noise.at_iso(800).gain_electrons_per_dn, 2.5 / 8.0);
    EXPECT_DOUBLE_EQ(sample_calibration().noise.at_iso(800).read_noise_dn, 3.0);
}

TEST(NoiseModel, BadPerIsoEntriesNameTheirKey) {
    auto j = to_json(sample_calibration());
    j["noise"]["per_iso"] = {{{"iso", 400}, {"gain_electrons_per_dn", 0.0}, {"read_noise_dn", 4.0}}};
    EXPECT_NE(error_of(j).find("noise.per_iso[0].gain_electrons_per_dn"), std::string::npos) << error_of(j);
    j["noise"]["per_iso"] = {{{"iso", 800}, {"gain_electrons_per_dn", 0.3}, {"read_noise_dn", 4.0}},
                             {{"iso", 400}, {"gain_electrons_per_dn", 0.6}, {"read_noise_dn", 4.0}}};
    EXPECT_NE(error_of(j).find("noise.per_iso[1].iso"), std::string::npos) << error_of(j);
    j["noise"]["per_iso"] = {{{"iso", 400}, {"gain", 0.6}, {"read_noise_dn", 4.0}}};
    EXPECT_NE(error_of(j).find("noise.per_iso[0]"), std::string::npos) << error_of(j);
}

}  // namespace
}  // namespace skyprobe
