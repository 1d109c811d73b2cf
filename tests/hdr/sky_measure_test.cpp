// measure_sky counts a probe's validity channel over its sky and averages its zenith;
// describe_unmeasurable_sky words the status line.
#include "skyprobe/hdr/sky_measure.hpp"

#include <gtest/gtest.h>

namespace skyprobe {
namespace {

// A 40x40 probe with the image circle of radius 18 at its centre: outside it, outside_image;
// inside, `valid_rows` rows from the top valid, the rest underexposed, all at `cd_m2`.
Probe probe_with(int valid_rows, float cd_m2) {
    Probe p;
    p.width_px = 40;
    p.height_px = 40;
    p.fisheye = {20.0, 20.0, 18.0, 0.0};
    p.rgb_cd_m2.assign(40 * 40 * 3, cd_m2);
    p.validity.assign(40 * 40, static_cast<std::uint8_t>(Validity::outside_image));
    for (int y = 0; y < 40; ++y) {
        for (int x = 0; x < 40; ++x) {
            const double dx = x + 0.5 - 20.0, dy = y + 0.5 - 20.0;
            if (dx * dx + dy * dy > 18.0 * 18.0) continue;
            p.validity[static_cast<std::size_t>(y * 40 + x)] =
                static_cast<std::uint8_t>(y < valid_rows ? Validity::valid : Validity::underexposed_all);
        }
    }
    return p;
}

TEST(SkyMeasure, CountsTheSkyOnlyAndAveragesTheZenith) {
    const SkyMeasure none = measure_sky(probe_with(0, 0.3f));
    EXPECT_GT(none.sky_pixels, 900u);
    EXPECT_EQ(none.valid_pixels, 0u);
    EXPECT_EQ(none.underexposed_pixels, none.sky_pixels);
    EXPECT_DOUBLE_EQ(none.valid_sky_fraction, 0.0);
    EXPECT_NEAR(none.zenith_cd_m2, 0.3, 1e-6);
    EXPECT_TRUE(none.too_dark());

    const SkyMeasure half = measure_sky(probe_with(20, 1200.0f));
    EXPECT_NEAR(half.valid_sky_fraction, 0.5, 0.01);
    EXPECT_EQ(half.valid_pixels + half.underexposed_pixels, half.sky_pixels);
    EXPECT_NEAR(half.zenith_cd_m2, 1200.0, 1e-3);

    const SkyMeasure all = measure_sky(probe_with(40, 5000.0f));
    EXPECT_DOUBLE_EQ(all.valid_sky_fraction, 1.0);
}

TEST(SkyMeasure, AProbeWithoutPixelsMeasuresNothing) {
    const SkyMeasure m = measure_sky(Probe{});
    EXPECT_EQ(m.sky_pixels, 0u);
    EXPECT_DOUBLE_EQ(m.valid_sky_fraction, 0.0);
    EXPECT_DOUBLE_EQ(m.zenith_cd_m2, 0.0);
}

TEST(SkyMeasure, TheStatusLineNamesTheSunAndTheZenith) {
    const SkyMeasure dark = measure_sky(probe_with(0, 0.3f));
    EXPECT_EQ(describe_unmeasurable_sky(dark, -5.23),
              "too dark to measure (sun \u22125.2\u00b0, sky 0.3 cd/m\u00b2 at the zenith)");
    Probe bright = probe_with(0, 48000.0f);
    for (auto& v : bright.validity) {
        if (v == static_cast<std::uint8_t>(Validity::underexposed_all))
            v = static_cast<std::uint8_t>(Validity::saturated_all);
    }
    EXPECT_EQ(describe_unmeasurable_sky(measure_sky(bright), 12.04),
              "too bright to measure (sun 12.0\u00b0, sky 48000 cd/m\u00b2 at the zenith)");
}

}  // namespace
}  // namespace skyprobe
