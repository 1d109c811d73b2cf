// Illuminance on any plane and the geometry tables the products share.
#include <gtest/gtest.h>

#include <cmath>

#include "sim_probe.hpp"
#include "skyprobe/products/compute.hpp"

namespace skyprobe {
namespace {

TEST(PlaneIlluminance, HorizontalAndVerticalPlanesAreTheGhiAndTheFacades) {
    const test::SimProbe& s = test::shared_probe({});
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    const SkyProducts p = compute_products(s.probe, g);
    const double ghi = *p.illuminance.ghi_lx.value;
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {123.0, 0.0}).value, ghi, 1e-9 * ghi);
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {0.0, 90.0}).value, *p.illuminance.vertical_lx.N.value, 1e-3);
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {90.0, 90.0}).value, *p.illuminance.vertical_lx.E.value, 1e-3);
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {180.0, 90.0}).value, *p.illuminance.vertical_lx.S.value, 1e-3);
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {270.0, 90.0}).value, *p.illuminance.vertical_lx.W.value, 1e-3);
    // Facing the ground: no sky at all, only what the ground reflects.
    EXPECT_EQ(*plane_illuminance(s.probe, g, {0.0, 180.0}).value, 0.0);
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {0.0, 180.0}, 0.2).value, 0.2 * ghi, 1e-6 * ghi);
    // A south wall with a ground of albedo 0.2 gets half its reflected light.
    EXPECT_NEAR(*plane_illuminance(s.probe, g, {180.0, 90.0}, 0.2).value, *p.illuminance.vertical_lx.S.value + 0.1 * ghi,
                1e-6 * ghi);
    // Tilted toward the sun: more than the horizontal.
    EXPECT_GT(*plane_illuminance(s.probe, g, {*p.sun.azimuth_deg.value, 90.0 - *p.sun.elevation_deg.value}).value, ghi);
}

TEST(PlaneIlluminance, BadArgumentsAndAnotherProbesTablesAreRefused) {
    const test::SimProbe& s = test::shared_probe({});
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    EXPECT_THROW(plane_illuminance(s.probe, g, {0.0, 190.0}), std::invalid_argument);
    EXPECT_THROW(plane_illuminance(s.probe, g, {std::nan(""), 10.0}), std::invalid_argument);
    EXPECT_THROW(plane_illuminance(s.probe, g, {0.0, 10.0}, 1.5), std::invalid_argument);
    ProductOptions bad;
    bad.ground_albedo = -0.1;
    EXPECT_THROW(compute_products(s.probe, g, bad), std::invalid_argument);
    const ProbeGeometry truth_tables = ProbeGeometry::of(s.truth, s.calibration);
    EXPECT_THROW(compute_products(s.probe, truth_tables), std::invalid_argument);
    Probe broken = s.probe;
    broken.validity.pop_back();
    EXPECT_THROW(compute_products(broken, g), std::invalid_argument);
}

TEST(ProbeGeometryTables, AreBuiltOncePerCalibrationAndProbeSize) {
    const test::SimProbe& s = test::shared_probe({});
    ProbeGeometryCache cache;
    const ProbeGeometry* first = &cache.get(s.probe, s.calibration);
    EXPECT_EQ(&cache.get(s.probe, s.calibration), first);
    EXPECT_TRUE(first->matches(s.probe));
    EXPECT_FALSE(first->matches(s.truth));
    const ProbeGeometry& other = cache.get(s.truth, s.calibration);
    EXPECT_TRUE(other.matches(s.truth));
    // Without the rig's calibration the probe's own fisheye gives the same integrals.
    const ProbeGeometry own = ProbeGeometry::of(s.probe);
    const double with = *compute_products(s.probe, ProbeGeometry::of(s.probe, s.calibration)).illuminance.ghi_lx.value;
    EXPECT_NEAR(*compute_products(s.probe, own).illuminance.ghi_lx.value, with, 1e-9 * with);
    EXPECT_THROW(ProbeGeometry(s.calibration, 0, 10, s.probe.fisheye), std::invalid_argument);
}

TEST(ProbeGeometryTables, RunsCoverEveryTableEntryInRowOrder) {
    const test::SimProbe& s = test::shared_probe({});
    const ProbeGeometry g = ProbeGeometry::of(s.probe, s.calibration);
    ASSERT_FALSE(g.runs().empty());
    std::size_t k = 0;
    for (const ProbeGeometry::Run& run : g.runs()) {
        ASSERT_EQ(run.k_begin, k);
        ASSERT_GT(run.length, 0u);
        for (std::uint32_t i = 0; i < run.length; ++i, ++k) {
            ASSERT_EQ(g.pixel_index(k), static_cast<std::size_t>(run.y) * static_cast<std::size_t>(s.probe.width_px) +
                                            run.x_begin + i);
        }
    }
    EXPECT_EQ(k, g.size());
}

}  // namespace
}  // namespace skyprobe
