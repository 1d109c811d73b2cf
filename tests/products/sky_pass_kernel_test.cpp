// The sky pass's AVX2 kernel against its baseline kernel, run by run over a real probe of a
// scattered sky: the same sums (to the order of their additions) and the same cloud mask.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "cloud_reference.hpp"
#include "products/sim_probe.hpp"
#include "sky_pass_kernel.hpp"
#include "skyprobe/products/clouds.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "sun_measure.hpp"

namespace skyprobe {
namespace {

using namespace products_detail;

TEST(SkyPassKernel, TheAvx2AndBaselineKernelsGiveTheSameSumsAndMask) {
    ASSERT_TRUE(run_kernel_avx2_available()) << "this test compares the AVX2 kernel with the baseline one";
    test::SimSpec spec;
    spec.weather = WeatherPreset::scattered;
    const test::SimProbe& s = test::shared_probe(spec);
    const Probe& p = s.probe;
    const ProbeGeometry g = ProbeGeometry::of(p, s.calibration);
    std::string why_not;
    const auto reference = CloudReference::prepare(p, g, p.metadata.sun, why_not);
    ASSERT_TRUE(reference) << why_not;
    const double kDeg = std::numbers::pi / 180.0;
    std::vector<std::uint8_t> mask_baseline(p.validity.size(), 9), mask_avx2(p.validity.size(), 9);
    CloudReference::Row row;
    double ghi_baseline = 0.0, ghi_avx2 = 0.0;
    int near = 0;
    for (const ProbeGeometry::Run& run : g.runs()) {
        reference->fill_row(static_cast<int>(run.y), row);
        const std::size_t o0 = static_cast<std::size_t>(run.y) * static_cast<std::size_t>(p.width_px) + run.x_begin;
        RunInputs in{&p.validity[o0],
                     &p.rgb_cd_m2[3 * o0],
                     g.direction(run.k_begin),
                     &g.solid_angle_table_sr()[run.k_begin],
                     &mask_baseline[o0],
                     &row,
                     static_cast<int>(run.x_begin),
                     static_cast<int>(run.length),
                     p.luminance_weights,
                     to_unit_vector({p.metadata.sun.azimuth_deg, p.metadata.sun.apparent_elevation_deg}),
                     std::cos(kSunSearchDeg * kDeg),
                     std::cos(kCloudSunExclusionDeg * kDeg)};
        const RunSums a = run_kernel(in);
        in.mask = &mask_avx2[o0];
        const RunSums b = run_kernel_avx2(in);
        for (const auto& [x, y] : {std::pair{a.ghi, b.ghi},
                                   {a.north, b.north},
                                   {a.east, b.east},
                                   {a.south, b.south},
                                   {a.west, b.west},
                                   {a.classified_sr, b.classified_sr},
                                   {a.cloud_sr, b.cloud_sr}}) {
            ASSERT_NEAR(x, y, 1e-12 * std::abs(x) + 1e-300) << "row " << run.y;
        }
        ASSERT_EQ(a.saturated, b.saturated) << "row " << run.y;
        ASSERT_EQ(a.near_sun, b.near_sun) << "row " << run.y;
        ghi_baseline += a.ghi;
        ghi_avx2 += b.ghi;
        near += a.near_sun;
    }
    EXPECT_EQ(mask_baseline, mask_avx2);
    EXPECT_GT(ghi_baseline, 0.0);
    EXPECT_GT(near, 0);  // the sun's neighbourhood was in the runs compared
    EXPECT_NEAR(ghi_baseline, ghi_avx2, 1e-12 * ghi_baseline);
    // Both classes were met: the comparison covered cloud and clear pixels.
    EXPECT_NE(std::count(mask_baseline.begin(), mask_baseline.end(), static_cast<std::uint8_t>(CloudClass::cloud)), 0);
    EXPECT_NE(std::count(mask_baseline.begin(), mask_baseline.end(), static_cast<std::uint8_t>(CloudClass::clear)), 0);
}

}  // namespace
}  // namespace skyprobe
