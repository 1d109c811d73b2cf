// The products' one JSON form: names as the catalog and the CSV use them, limits with every figure,
// and a round trip that keeps everything.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "skyprobe/products/sky_products.hpp"

namespace skyprobe {
namespace {

SkyProducts sample() {
    SkyProducts p;
    p.illuminance.ghi_lx = MeasuredValue::of(95000.5, true);
    p.illuminance.dhi_lx = MeasuredValue::of(25000.25);
    p.illuminance.dni_lx = MeasuredValue::of(99000.0);
    p.illuminance.dni_from_difference_lx = MeasuredValue::of(98900.0);
    p.illuminance.dni_disagreement_fraction = MeasuredValue::of(-0.001);
    p.illuminance.vertical_lx = {MeasuredValue::of(10000.0), MeasuredValue::of(16000.0), MeasuredValue::of(92000.0, true),
                                 MeasuredValue::of(13000.0)};
    p.sun.azimuth_deg = MeasuredValue::not_available("sun not visible");
    p.sun.elevation_deg = MeasuredValue::not_available("sun not visible");
    p.sun.illuminance_lx = MeasuredValue::of(12.0);
    p.sun.solid_angle_sr = MeasuredValue::of(0.006);
    p.sun.rgb = MeasuredRgb::of({1.0, 2.0, 3.0});
    p.sun.ephemeris_offset_deg = MeasuredValue::not_available("sun not visible");
    p.sun.visible = MeasuredFlag::of(false);
    p.sun.direct_share = MeasuredValue::of(0.0001);
    p.sun.ephemeris_azimuth_deg = 177.8;
    p.sun.ephemeris_elevation_deg = 44.7;
    p.clouds.fraction = MeasuredValue::of(0.97);
    return p;
}

TEST(ProductsJson, UsesTheCatalogsNamesAndCarriesEachFiguresLimits) {
    const nlohmann::json j = sample();
    EXPECT_EQ(j["illuminance"]["ghi_lx"]["value"], 95000.5);
    EXPECT_EQ(j["illuminance"]["ghi_lx"]["lower_bound"], true);
    EXPECT_EQ(j["illuminance"]["dhi_lx"]["lower_bound"], false);
    EXPECT_TRUE(j["illuminance"]["vertical_lx"].contains("N"));
    EXPECT_TRUE(j["illuminance"]["vertical_lx"].contains("W"));
    EXPECT_TRUE(j["illuminance"].contains("dni_from_difference_lx"));
    EXPECT_TRUE(j["sun"]["azimuth_deg"]["value"].is_null());
    EXPECT_EQ(j["sun"]["azimuth_deg"]["na"], "sun not visible");
    EXPECT_FALSE(j["sun"]["azimuth_deg"].contains("lower_bound"));
    EXPECT_EQ(j["sun"]["visible"]["value"], false);
    EXPECT_EQ(j["sun"]["rgb"]["value"].size(), 3u);
    for (const char* key : {"illuminance_lx", "solid_angle_sr", "ephemeris_offset_deg", "direct_share", "elevation_deg"}) {
        EXPECT_TRUE(j["sun"].contains(key)) << key;
    }
    EXPECT_EQ(j["clouds"]["fraction"]["value"], 0.97);
}

TEST(ProductsJson, RoundTripsExactly) {
    const SkyProducts p = sample();
    const nlohmann::json j = p;
    EXPECT_EQ(j.get<SkyProducts>(), p);
    EXPECT_EQ(nlohmann::json::parse(j.dump()).get<SkyProducts>(), p);
}

TEST(ProductsJson, AMissingOrMistypedKeyIsNamed) {
    nlohmann::json j = sample();
    j["illuminance"].erase("dhi_lx");
    try {
        (void)j.get<SkyProducts>();
        FAIL() << "a missing key was accepted";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("dhi_lx"), std::string::npos) << e.what();
    }
    nlohmann::json k = sample();
    k["sun"]["visible"]["value"] = "yes";
    EXPECT_THROW((void)k.get<SkyProducts>(), std::invalid_argument);
    nlohmann::json l = sample();
    l["sun"]["azimuth_deg"].erase("na");
    EXPECT_THROW((void)l.get<SkyProducts>(), std::invalid_argument);
}

TEST(ProductsJson, ANonFiniteFigureIsWrittenAsNotAvailable) {
    SkyProducts p = sample();
    p.illuminance.ghi_lx = MeasuredValue::of(std::numeric_limits<double>::infinity());
    const nlohmann::json j = p;
    EXPECT_TRUE(j["illuminance"]["ghi_lx"]["value"].is_null());
    EXPECT_EQ(j["illuminance"]["ghi_lx"]["na"], "not finite");
}

}  // namespace
}  // namespace skyprobe
