// The lat-long export: OpenEXR's latlong frame, exact solid angles, the probe's GHI kept (with the sun
// removed: map plus light), the file as written read back.
#include <gtest/gtest.h>

#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfStandardAttributes.h>

#include <cmath>
#include <filesystem>
#include <numbers>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "sim_probe.hpp"
#include "skyprobe/capture/exr_rgb.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/latlong.hpp"

namespace skyprobe {
namespace {

// ∫ L cosθ dΩ over the map's upper hemisphere (y is up).
double map_ghi_lx(const LatLongMap& m, const Rgb& w) {
    double sum = 0.0;
    for (int v = 0; v < m.height_px; ++v) {
        for (int u = 0; u < m.width_px; ++u) {
            const auto d = latlong_pixel_direction(m.width_px, m.height_px, u, v);
            if (d[1] <= 0.0) continue;
            const float* rgb = &m.rgb[3 * (static_cast<std::size_t>(v) * static_cast<std::size_t>(m.width_px) + static_cast<std::size_t>(u))];
            sum += (w[0] * rgb[0] + w[1] * rgb[1] + w[2] * rgb[2]) * d[1] * latlong_pixel_solid_angle_sr(m.width_px, m.height_px, u, v);
        }
    }
    return sum;
}

test::SimSpec clear_spec() { return {}; }

TEST(LatLong, TheFrameIsOpenExrsLatlongWithNorthAtMinusZ) {
    const int w = 64, h = 32;
    double total = 0.0;
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) total += latlong_pixel_solid_angle_sr(w, h, u, v);
    }
    EXPECT_NEAR(total, 4.0 * std::numbers::pi, 1e-9);
    // Row 0 is the zenith; the centre columns face south (+z); north (-z) is at the edges.
    EXPECT_NEAR(latlong_pixel_direction(w, h, 10, 0)[1], 1.0, 1e-12);
    const auto north = to_map_frame({0.0, 1.0, 0.0});
    EXPECT_EQ(north, (std::array<double, 3>{0.0, 0.0, -1.0}));
    EXPECT_EQ(latlong_pixel_of(w, h, north)[0] % (w - 1), 0);
    const auto east = latlong_pixel_of(w, h, to_map_frame({1.0, 0.0, 0.0}));
    EXPECT_NEAR(east[0], (w - 1) / 4.0, 0.5);  // left of the centre, as seen from inside
    EXPECT_EQ(latlong_pixel_of(w, h, to_map_frame({0.0, -1.0, 0.0}))[0], std::lround((w - 1) / 2.0));
    for (int v = 1; v < h - 1; ++v) {
        for (int u = 1; u < w - 1; ++u) {
            EXPECT_EQ(latlong_pixel_of(w, h, latlong_pixel_direction(w, h, u, v)), (std::array<int, 2>{u, v}));
        }
    }
    const std::array<double, 3> d{0.3, -0.4, 0.5};
    const auto back = from_map_frame(to_map_frame(d));
    for (std::size_t i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(back[i], d[i]);
    EXPECT_THROW(latlong_pixel_direction(63, 31, 0, 0), std::invalid_argument);
}

TEST(LatLong, TheMapKeepsTheProbesGhiWithTheSunKeptOrMovedIntoTheLight) {
    const test::SimProbe& s = test::shared_probe(clear_spec());
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    const double ghi = *compute_products(s.probe, g).illuminance.ghi_lx.value;
    for (int width : {512, 2048}) {
        LatLongOptions keep;
        keep.width_px = width;
        const LatLongMap kept = make_latlong(s.probe, g, keep);
        EXPECT_EQ(kept.height_px, width / 2);
        EXPECT_FALSE(kept.sun_light.has_value());
        EXPECT_NEAR(map_ghi_lx(kept, s.probe.luminance_weights) / ghi, 1.0, 0.005) << width;

        LatLongOptions remove = keep;
        remove.sun = SunInMap::remove;
        const LatLongMap removed = make_latlong(s.probe, g, remove);
        ASSERT_TRUE(removed.sun_light.has_value());
        const SunLight& light = *removed.sun_light;
        const double map_part = map_ghi_lx(removed, s.probe.luminance_weights);
        EXPECT_LT(map_part, 0.5 * ghi);  // the clear sun is most of the light
        EXPECT_NEAR((map_part + light.illuminance_lx * light.direction[1]) / ghi, 1.0, 0.005) << width;
        EXPECT_NEAR(std::hypot(light.direction[0], light.direction[1], light.direction[2]), 1.0, 1e-12);
        EXPECT_NEAR(std::asin(light.direction[1]) * 180.0 / std::numbers::pi, s.probe.metadata.sun.apparent_elevation_deg, 0.5);
        EXPECT_EQ(light.angular_diameter_deg, 5.0);
    }
}

TEST(LatLong, TheLowerHemisphereIsTheGroundColour) {
    const test::SimProbe& s = test::shared_probe(clear_spec());
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    LatLongOptions o;
    o.width_px = 128;
    o.ground_rgb_cd_m2 = {100.0, 200.0, 300.0};
    const LatLongMap m = make_latlong(s.probe, g, o);
    const float* below = &m.rgb[3 * (static_cast<std::size_t>(50) * 128 + 10)];
    EXPECT_NEAR(below[0], 100.0, 1e-3);
    EXPECT_NEAR(below[2], 300.0, 1e-3);
    o.ground_rgb_cd_m2 = {-1.0, 0.0, 0.0};
    EXPECT_THROW(make_latlong(s.probe, g, o), std::invalid_argument);
    o.ground_rgb_cd_m2 = {0.0, 0.0, 0.0};
    o.width_px = 100;
    EXPECT_NO_THROW(make_latlong(s.probe, g, o));
    o.width_px = 7;
    EXPECT_THROW(make_latlong(s.probe, g, o), std::invalid_argument);
}

TEST(LatLong, TheFileIsAFloatLatlongEnvmapThatReadsBack) {
    const test::SimProbe& s = test::shared_probe(clear_spec());
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    LatLongOptions o;
    o.width_px = 256;
    const LatLongMap m = make_latlong(s.probe, g, o);
    const auto dir = std::filesystem::temp_directory_path() / ("skyprobe-latlong-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const auto file = dir / "map.exr";
    write_latlong_exr(m, s.probe, file);
    Imf::InputFile in(file.string().c_str());
    ASSERT_TRUE(Imf::hasEnvmap(in.header()));
    EXPECT_EQ(Imf::envmap(in.header()), Imf::ENVMAP_LATLONG);
    const ExrRgbImage back = read_exr_rgb(file);
    EXPECT_EQ(back.width_px, 256);
    EXPECT_EQ(back.height_px, 128);
    EXPECT_EQ(back.rgb, m.rgb);
    EXPECT_THROW(write_latlong_exr(m, s.probe, dir / "missing" / "map.exr"), ProbeFileError);
    std::filesystem::remove_all(dir);
}

TEST(LatLong, TheSunLightAndGendaylitInputsSayWhatTheProductsSay) {
    const test::SimProbe& s = test::shared_probe(clear_spec());
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    const SkyProducts p = compute_products(s.probe, g);
    const auto light = measure_sun_light(s.probe, g);
    ASSERT_TRUE(light.has_value());
    EXPECT_NEAR(light->illuminance_lx, *p.sun.illuminance_lx.value, 1e-6 * light->illuminance_lx);
    const nlohmann::json j = *light;
    EXPECT_EQ(j.get<SunLight>().illuminance_lx, light->illuminance_lx);
    const auto gd = gendaylit_inputs(p);
    ASSERT_TRUE(gd.has_value());
    EXPECT_NEAR(gd->azimuth_deg, *p.sun.azimuth_deg.value - 180.0, 1e-9);  // the sun is just east of south
    EXPECT_EQ(gd->direct_normal_lx, *p.illuminance.dni_lx.value);
    EXPECT_EQ(gd->diffuse_horizontal_lx, *p.illuminance.dhi_lx.value);
    EXPECT_EQ(gd->command_line().rfind("gendaylit -ang ", 0), 0u);
    SkyProducts night = p;
    night.sun.ephemeris_elevation_deg = -20.0;
    EXPECT_FALSE(gendaylit_inputs(night).has_value());
    EXPECT_EQ(sun_in_map_from_name("remove"), SunInMap::remove);
    EXPECT_THROW(sun_in_map_from_name("drop"), std::invalid_argument);
}

}  // namespace
}  // namespace skyprobe
