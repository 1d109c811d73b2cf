// A day's summary: the exposure and sunshine integrals on series whose answer is known, and the
// Langley fit recovering the simulator's own sun extinction beta per channel from a clear simulated
// day's probes (products computed from the pipeline's probes, kept in a real SQLite catalog).
#include <cmath>

#include <gtest/gtest.h>

#include "daemon/daemon_test_support.hpp"
#include "products/sim_probe.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/daemon/day_summary.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;

ProductsSeriesRow row_at(UtcTime t, std::optional<double> ghi_lx, std::optional<double> dni_lx,
                         double elevation_deg = 40.0) {
    ProductsSeriesRow r;
    r.capture_start = t;
    r.sun_apparent_elevation_deg = elevation_deg;
    r.products.sun.ephemeris_elevation_deg = elevation_deg;
    r.products.illuminance.ghi_lx = ghi_lx ? MeasuredValue::of(*ghi_lx) : MeasuredValue::not_available("test");
    r.products.illuminance.dni_lx = dni_lx ? MeasuredValue::of(*dni_lx) : MeasuredValue::not_available("test");
    r.products.sun.visible = MeasuredFlag::not_available("test");
    return r;
}

TEST(DaySummary, ExposureIsTheTrapezoidOfGhiAndAGapIsNotBridged) {
    const UtcTime t0 = parse_iso8601("2026-06-21T10:00:00Z");
    const std::vector<ProductsSeriesRow> rows{row_at(t0, 10000.0, 0.0), row_at(t0 + 10min, 30000.0, 0.0),
                                              row_at(t0 + 20min, 30000.0, 0.0),
                                              row_at(t0 + 120min, 90000.0, 0.0)};  // after a gap
    DaySummaryOptions options;
    options.max_gap_s = 900.0;
    const DaySummary s = summarise_day(rows, options);
    EXPECT_EQ(s.probes, 4);
    EXPECT_EQ(s.gaps, 1);
    EXPECT_DOUBLE_EQ(s.bridged_s, 1200.0);
    ASSERT_TRUE(s.daylight_exposure_lx_h.value);
    EXPECT_NEAR(*s.daylight_exposure_lx_h.value, 20000.0 / 6.0 + 30000.0 / 6.0, 1e-9);
    EXPECT_FALSE(s.daylight_exposure_lx_h.lower_bound);
}

TEST(DaySummary, SunshineCountsTheTimeDirectLightIsAboveTheThresholdInterpolatingCrossings) {
    const UtcTime t0 = parse_iso8601("2026-06-21T10:00:00Z");
    // 0 -> 24000 lx crosses 12000 halfway; 24000 -> 24000 shines throughout; then the sun sets.
    const std::vector<ProductsSeriesRow> rows{row_at(t0, 1.0, 0.0), row_at(t0 + 10min, 1.0, 24000.0),
                                              row_at(t0 + 20min, 1.0, 24000.0),
                                              row_at(t0 + 30min, 1.0, std::nullopt, -2.0)};
    DaySummaryOptions options;
    options.sunshine_threshold_lx = 12000.0;
    const DaySummary s = summarise_day(rows, options);
    ASSERT_TRUE(s.sunshine_duration_s.value);
    // 300 s + 600 s, and from 24000 to 0 (the sun down) the last 300 s.
    EXPECT_NEAR(*s.sunshine_duration_s.value, 1200.0, 1e-9);
}

TEST(DaySummary, WithoutTwoProbesNothingIsIntegratedAndTheReasonSaysSo) {
    const DaySummary s = summarise_day({row_at(parse_iso8601("2026-06-21T10:00:00Z"), 1.0, 1.0)}, {});
    EXPECT_FALSE(s.daylight_exposure_lx_h.value);
    EXPECT_NE(s.daylight_exposure_lx_h.na_reason.find("max_gap_s"), std::string::npos);
    EXPECT_FALSE(s.sunshine_duration_s.value);
    for (const auto& c : s.extinction.rgb) {
        EXPECT_FALSE(c.beta.value);
        EXPECT_FALSE(c.beta.na_reason.empty());
    }
}

TEST(DaySummary, TheLangleyFitDropsACloudedSunAndRecoversAnExactLine) {
    const UtcTime t0 = parse_iso8601("2026-06-21T06:00:00Z");
    const Rgb alpha{120000.0, 110000.0, 100000.0};
    const Rgb beta{0.20, 0.25, 0.30};
    std::vector<ProductsSeriesRow> rows;
    for (int k = 0; k < 8; ++k) {
        const double elevation = 10.0 + 8.0 * k;
        const double m = kasten_young_air_mass(90.0 - elevation);
        ProductsSeriesRow r = row_at(t0 + std::chrono::minutes(30 * k), 1.0, 1.0, elevation);
        Rgb rgb{};
        for (std::size_t c = 0; c < 3; ++c) rgb[c] = alpha[c] * std::exp(-beta[c] * m) * (k == 3 ? 0.3 : 1.0);
        r.products.sun.rgb = MeasuredRgb::of(rgb);
        r.products.sun.visible = MeasuredFlag::of(true);
        rows.push_back(r);
    }
    const DaySummary s = summarise_day(rows, {});
    EXPECT_EQ(s.extinction.points, 8);
    for (std::size_t c = 0; c < 3; ++c) {
        const ExtinctionChannel& ch = s.extinction.rgb[c];
        ASSERT_TRUE(ch.beta.value) << ch.beta.na_reason;
        EXPECT_EQ(ch.points, 7) << "the dimmed probe is dropped";
        EXPECT_NEAR(*ch.beta.value, beta[c], 1e-9);
        EXPECT_NEAR(*ch.alpha_lx.value, alpha[c], 1e-6 * alpha[c]);
        EXPECT_NEAR(*ch.residual_rms.value, 0.0, 1e-9);
    }
}

// Morning to noon of the paper's clear Los Angeles day, one probe an hour, products kept in a
// real catalog and read back as the day's series.
TEST(DaySummary, TheExtinctionFitRecoversTheSimulatorsBetaPerChannelOnAClearDay) {
    TempDir dir("langley");
    Catalog catalog(dir.path / "catalog.sqlite3");
    ProbeGeometryCache geometry;
    const char* times[] = {"2004-02-19T15:30:00Z", "2004-02-19T16:00:00Z", "2004-02-19T16:40:00Z",
                           "2004-02-19T17:30:00Z", "2004-02-19T18:30:00Z", "2004-02-19T20:00:00Z"};
    for (const char* t : times) {
        test::SimSpec spec;
        spec.time = t;
        const test::SimProbe sim = test::simulate_probe(spec);
        ProbeRow row;
        row.capture_start = sim.probe.metadata.capture_start;
        row.capture_end = sim.probe.metadata.capture_end;
        row.exr_path = std::string("probes/") + t + ".exr";
        const std::int64_t id = catalog.insert_probe(row);
        const SkyProducts p = compute_products(sim.probe, geometry.get(sim.probe, sim.calibration));
        catalog.put_products(id, p, sim.probe.metadata.sun.apparent_elevation_deg, row.capture_end);
    }
    const auto series =
        catalog.products_series(parse_iso8601("2004-02-19T00:00:00Z"), parse_iso8601("2004-02-20T00:00:00Z"));
    ASSERT_EQ(series.size(), std::size(times));
    const DaySummary s = summarise_day(series, {});

    SceneConfig scene;
    scene.site = {test::SimSpec{}.latitude_deg, test::SimSpec{}.longitude_deg, 100.0};
    scene.weather = WeatherPreset::clear;
    const Rgb truth = SkyScene(scene).sun_extinction_per_air_mass();
    // The fit takes the probes whose disc shows unsaturated; a disc saturated in every frame (a lower
    // bound) says too little about its colour.
    int usable = 0;
    for (const auto& r : series) usable += *r.products.sun.visible.value && !r.products.sun.rgb.lower_bound;
    EXPECT_GE(usable, 4);
    EXPECT_EQ(s.extinction.points, usable);
    EXPECT_GT(s.extinction.max_air_mass - s.extinction.min_air_mass, 1.0);
    for (std::size_t c = 0; c < 3; ++c) {
        const ExtinctionChannel& ch = s.extinction.rgb[c];
        ASSERT_TRUE(ch.beta.value) << ch.beta.na_reason;
        EXPECT_NEAR(*ch.beta.value, truth[c], 0.05 * truth[c]) << "channel " << c;
        EXPECT_EQ(ch.points, usable) << "channel " << c;
        std::printf("extinction channel %zu: beta %.4f, simulator %.4f, ratio %.4f, residual %.4f\n", c, *ch.beta.value,
                    truth[c], *ch.beta.value / truth[c], *ch.residual_rms.value);
    }
}

}  // namespace
}  // namespace skyprobe::daemon
