#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "hdr/synthetic.hpp"
#include "skyprobe/hdr/develop.hpp"

namespace skyprobe {
namespace {

MergedMosaic constant_mosaic(const Calibration& c, double r, double g, double b) {
    MergedMosaic m;
    m.width_px = c.width_px;
    m.height_px = c.height_px;
    m.value.assign(static_cast<std::size_t>(c.width_px * c.height_px), 0.0f);
    m.validity.assign(m.value.size(), static_cast<std::uint8_t>(Validity::outside_image));
    m.f_numbers = {4.0};
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const std::size_t i = static_cast<std::size_t>(y * c.width_px + x);
            if (test::rho_of_pixel(c, x, y) > 1.0) {
                continue;
            }
            const CfaColor col = m.cfa.color(x, y);
            m.value[i] = static_cast<float>(col == CfaColor::red ? r : col == CfaColor::green ? g : b);
            m.validity[i] = 0;
        }
    }
    return m;
}

Calibration colour_calibration() {
    auto c = test::synthetic_calibration(64, 48);
    c.nd_correction = {1000, 0, 0, 0, 1100, 0, 0, 0, 1300};
    c.camera_to_rgb_cd_m2 = {1.5, -0.3, -0.1, -0.2, 1.4, -0.2, 0.0, -0.4, 1.6};
    return c;
}

Rgb expected_rgb(const Calibration& c, const Rgb& cam) {
    return multiply(multiply(c.camera_to_rgb_cd_m2, c.nd_correction), cam);
}

TEST(Develop, HalfSizeAppliesTheNdAndAbsoluteMatricesAndHalvesTheGeometry) {
    const auto c = colour_calibration();
    const MergedMosaic m = constant_mosaic(c, 2.0, 3.0, 1.5);
    ProbeMetadata meta;
    meta.strategy = "paper";
    DevelopStats stats;
    const Probe p = develop(m, c, DemosaicMode::half_size, meta, &stats);
    ASSERT_EQ(p.width_px, 32);
    ASSERT_EQ(p.height_px, 24);
    EXPECT_DOUBLE_EQ(p.fisheye.center_x_px, c.fisheye.center_x_px / 2);
    EXPECT_DOUBLE_EQ(p.fisheye.radius_px, c.fisheye.radius_px / 2);
    EXPECT_EQ(p.metadata.strategy, "paper");
    const Rgb want = expected_rgb(c, {2.0, 3.0, 1.5});
    const std::size_t centre = static_cast<std::size_t>(12 * 32 + 16);
    for (std::size_t ch = 0; ch < 3; ++ch) {
        EXPECT_NEAR(p.rgb_cd_m2[3 * centre + ch], want[ch], 1e-6 * std::abs(want[ch]));
    }
    EXPECT_EQ(p.validity[centre], 0);
    EXPECT_EQ(p.validity[0], static_cast<std::uint8_t>(Validity::outside_image));
    EXPECT_EQ(p.rgb_cd_m2[0], 0.0f);
    EXPECT_NEAR(c.luminance_cd_m2({p.rgb_cd_m2[3 * centre], p.rgb_cd_m2[3 * centre + 1], p.rgb_cd_m2[3 * centre + 2]}),
                c.luminance_cd_m2(want), 1e-6 * c.luminance_cd_m2(want));
    EXPECT_EQ(stats.negative_clipped, 0u);
}

TEST(Develop, HalfSizeValidityIsTheWorstOfTheBlock) {
    const auto c = colour_calibration();
    MergedMosaic m = constant_mosaic(c, 2.0, 3.0, 1.5);
    auto at = [&](int x, int y) -> std::uint8_t& { return m.validity[static_cast<std::size_t>(y * 64 + x)]; };
    at(32, 24) = static_cast<std::uint8_t>(Validity::underexposed_all);             // block (16, 12)
    at(34, 24) = static_cast<std::uint8_t>(Validity::underexposed_all);             // block (17, 12)
    at(35, 25) = static_cast<std::uint8_t>(Validity::saturated_all);                // block (17, 12)
    const Probe p = develop(m, c, DemosaicMode::half_size, {});
    EXPECT_EQ(p.validity[12 * 32 + 16], static_cast<std::uint8_t>(Validity::underexposed_all));
    EXPECT_EQ(p.validity[12 * 32 + 17], static_cast<std::uint8_t>(Validity::saturated_all));
    EXPECT_EQ(validity_severity(Validity::outside_image), 3);
}

TEST(Develop, FullSizeBilinearReproducesAConstantColourAndMasksTheRim) {
    const auto c = colour_calibration();
    const MergedMosaic m = constant_mosaic(c, 2.0, 3.0, 1.5);
    const Probe p = develop(m, c, DemosaicMode::full_size, {});
    ASSERT_EQ(p.width_px, 64);
    const Rgb want = expected_rgb(c, {2.0, 3.0, 1.5});
    int inside = 0;
    for (int y = 0; y < 48; ++y) {
        for (int x = 0; x < 64; ++x) {
            const std::size_t o = static_cast<std::size_t>(y * 64 + x);
            if (p.validity[o] != 0) {
                EXPECT_EQ(p.rgb_cd_m2[3 * o], 0.0f);
                continue;
            }
            ++inside;
            for (std::size_t ch = 0; ch < 3; ++ch) {
                ASSERT_NEAR(p.rgb_cd_m2[3 * o + ch], want[ch], 1e-6 * std::abs(want[ch])) << x << "," << y;
            }
        }
    }
    EXPECT_GT(inside, 1200);
}

TEST(Develop, ChannelsBelowZeroAreDesaturatedKeepingTheLuminance) {
    const auto c = colour_calibration();
    // Pure green camera signal: the matrix's negative off-diagonals drive red and blue below zero.
    const MergedMosaic m = constant_mosaic(c, 0.0, 3.0, 0.0);
    DevelopStats stats;
    const Probe p = develop(m, c, DemosaicMode::half_size, {}, &stats);
    EXPECT_GT(stats.gamut_desaturated_px, 0u);
    EXPECT_EQ(stats.negative_clipped, 0u);
    const double want_luminance = c.luminance_cd_m2(expected_rgb(c, {0.0, 3.0, 0.0}));
    ASSERT_GT(want_luminance, 0.0);
    const std::size_t centre = static_cast<std::size_t>(12 * 32 + 16);
    const Rgb got{p.rgb_cd_m2[3 * centre], p.rgb_cd_m2[3 * centre + 1], p.rgb_cd_m2[3 * centre + 2]};
    EXPECT_NEAR(c.luminance_cd_m2(got), want_luminance, 1e-6 * want_luminance);
    EXPECT_EQ(std::min({got[0], got[1], got[2]}), 0.0);
    for (float v : p.rgb_cd_m2) {
        ASSERT_GE(v, 0.0f);
        ASSERT_TRUE(std::isfinite(v));
    }
}

TEST(Develop, APointSourceOnOneCfaColourKeepsItsLuminanceIntegral) {
    // The sun's disc on a small frame lights one CFA sample of a block: the block's colour is far
    // outside the gamut. Clipping the negative channels would add energy to the disc (+0.5% of
    // the sun's energy at full resolution); the integral must be what the linear develop gives.
    const auto c = colour_calibration();
    for (const auto mode : {DemosaicMode::half_size, DemosaicMode::full_size}) {
        for (const int x : {32, 33}) {  // a red and a green sample of row 24
            MergedMosaic m = constant_mosaic(c, 2.0, 3.0, 1.5);
            const std::size_t i = static_cast<std::size_t>(24 * 64 + x);
            const double background = m.value[i];
            m.value[i] = 1e6f;
            const Probe bright = develop(m, c, mode, {});
            const Probe flat = develop(constant_mosaic(c, 2.0, 3.0, 1.5), c, mode, {});
            double excess = 0.0;
            for (std::size_t o = 0; o < bright.validity.size(); ++o) {
                const Rgb a{bright.rgb_cd_m2[3 * o], bright.rgb_cd_m2[3 * o + 1], bright.rgb_cd_m2[3 * o + 2]};
                const Rgb b{flat.rgb_cd_m2[3 * o], flat.rgb_cd_m2[3 * o + 1], flat.rgb_cd_m2[3 * o + 2]};
                excess += c.luminance_cd_m2(a) - c.luminance_cd_m2(b);
            }
            // Linear develop: the extra camera signal on colour `col` through the matrices, times the
            // weight the demosaic gives that one sample summed over the probe's pixels: half size, 1
            // (a green is half of its block's mean of two); full size, 1 for the pixel itself plus the
            // bilinear shares of its neighbours (red/blue: 4 x 1/2 + 4 x 1/4, green: 4 x 1/4).
            Rgb cam{0.0, 0.0, 0.0};
            const auto col = static_cast<std::size_t>(m.cfa.color(x, 24));
            cam[col] = 1e6 - background;
            const double per_sample = c.luminance_cd_m2(expected_rgb(c, cam));
            const double weight = mode == DemosaicMode::half_size ? (col == 1 ? 0.5 : 1.0) : (col == 1 ? 2.0 : 4.0);
            const double want = per_sample * weight;
            EXPECT_NEAR(excess, want, 1e-5 * std::abs(want)) << (mode == DemosaicMode::half_size ? "half" : "full")
                                                             << " colour " << col;
        }
    }
}

// A mosaic with structure everywhere: every pixel its own value, some samples saturated or
// underexposed, a horizon mask, and each Bayer layout.
MergedMosaic textured_mosaic(const Calibration& c, const CfaPattern& cfa) {
    MergedMosaic m = constant_mosaic(c, 1.0, 1.0, 1.0);
    m.cfa = cfa;
    std::uint32_t state = 12345u;
    for (std::size_t i = 0; i < m.value.size(); ++i) {
        state = state * 1664525u + 1013904223u;
        if (m.validity[i] == static_cast<std::uint8_t>(Validity::outside_image)) continue;
        m.value[i] = 0.5f + static_cast<float>(state >> 8) * (1.0f / 16777216.0f) * 1e4f;
        if ((state >> 4) % 97 == 0) m.validity[i] = static_cast<std::uint8_t>(Validity::saturated_all);
        if ((state >> 4) % 89 == 0) m.validity[i] = static_cast<std::uint8_t>(Validity::underexposed_all);
    }
    return m;
}

TEST(Develop, FullSizeFastPathIsBitIdenticalToTheReferenceLoop) {
    auto c = colour_calibration();
    c.horizon_min_elevation_deg.assign(360, 0.0);
    for (int az = 200; az <= 230; ++az) c.horizon_min_elevation_deg[static_cast<std::size_t>(az)] = 30.0;
    for (const char* layout : {"RGGB", "BGGR", "GRBG", "GBRG"}) {
        const MergedMosaic m = textured_mosaic(c, CfaPattern::from_name(layout));
        DevelopStats fast_stats, reference_stats;
        const Probe fast = develop(m, c, DemosaicMode::full_size, {}, &fast_stats, DevelopKernel::automatic);
        const Probe reference = develop(m, c, DemosaicMode::full_size, {}, &reference_stats, DevelopKernel::reference);
        ASSERT_EQ(fast.validity, reference.validity) << layout;
        ASSERT_EQ(fast.rgb_cd_m2.size(), reference.rgb_cd_m2.size());
        for (std::size_t i = 0; i < fast.rgb_cd_m2.size(); ++i) {
            ASSERT_EQ(fast.rgb_cd_m2[i], reference.rgb_cd_m2[i]) << layout << " at " << i / 3;
        }
        EXPECT_EQ(fast_stats.below_horizon_px, reference_stats.below_horizon_px);
        EXPECT_EQ(fast_stats.gamut_desaturated_px, reference_stats.gamut_desaturated_px);
        EXPECT_GT(reference_stats.below_horizon_px, 0u);
    }
}

TEST(Develop, HorizonMaskSetsPixelsOutside) {
    auto c = colour_calibration();
    c.horizon_min_elevation_deg.assign(360, 0.0);
    for (int az = 80; az <= 100; ++az) {
        c.horizon_min_elevation_deg[static_cast<std::size_t>(az)] = 45.0;  // a building to the east
    }
    const MergedMosaic m = constant_mosaic(c, 2.0, 3.0, 1.5);
    DevelopStats stats;
    const Probe p = develop(m, c, DemosaicMode::half_size, {}, &stats);
    EXPECT_GT(stats.below_horizon_px, 0u);
    // East is to the left of centre at low elevation: (centre_x - 0.8 R, centre_y).
    const int i = static_cast<int>(p.fisheye.center_x_px - 0.8 * p.fisheye.radius_px);
    const int j = static_cast<int>(p.fisheye.center_y_px);
    EXPECT_EQ(p.validity[static_cast<std::size_t>(j * p.width_px + i)], static_cast<std::uint8_t>(Validity::outside_image));
}

TEST(Develop, RejectsAMosaicThatDoesNotMatchTheCalibration) {
    const auto c = colour_calibration();
    MergedMosaic m = constant_mosaic(c, 1, 1, 1);
    auto other = c;
    other.width_px = 128;
    EXPECT_THROW(develop(m, other, DemosaicMode::half_size, {}), std::invalid_argument);
    m.value.pop_back();
    EXPECT_THROW(develop(m, c, DemosaicMode::half_size, {}), std::invalid_argument);
}

}  // namespace
}  // namespace skyprobe
