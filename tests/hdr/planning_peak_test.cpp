// The planning summary's peak: the brightest raw site the next probe's solar disc can give, whatever
// its sub-pixel position and CFA colour. Discs are rendered here by brute force (32x32 subsamples per
// pixel through the calibration's own projection and the angular distance to the sun), independently of
// the estimator's analytic ellipse.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "hdr/synthetic.hpp"
#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/planning_summary.hpp"
#include "skyprobe/hdr/solar_disc.hpp"

namespace skyprobe {
namespace {

constexpr double kDiscRadiusDeg = 0.265;

struct DiscScene {
    double centre_x_px = 0.0;  // continuous coordinates of the disc's centre
    double centre_y_px = 0.0;
    std::array<double, 3> disc_mean{};  // mean radiance over the disc per colour (DN per unit exposure)
    std::array<double, 3> sky{};        // uniform sky per colour
    double limb_u = kSolarLimbDarkeningU;
    // Circumsolar aureole of the disc's colour: aureole·(0.5°/γ)² of its mean at angle γ (the
    // simulator's form; 1.25e-3 is its clear sky's).
    double aureole = 1.25e-3;
};

// Limb-darkened weight (mean 1 over the disc) at angular distance gamma_deg from the centre.
double limb_weight(double gamma_deg, double u) {
    const double q = gamma_deg / kDiscRadiusDeg;
    if (q >= 1.0) return 0.0;
    return (1.0 - u * (1.0 - std::sqrt(1.0 - q * q))) / (1.0 - u / 3.0);
}

// A merged mosaic of the sky with the disc box-filtered into its pixels.
MergedMosaic render(const Calibration& c, const DiscScene& scene) {
    MergedMosaic m;
    m.width_px = c.width_px;
    m.height_px = c.height_px;
    m.f_numbers = {16.0};
    const std::size_t n = static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px);
    m.value.assign(n, 0.0f);
    m.validity.assign(n, static_cast<std::uint8_t>(Validity::outside_image));
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            if (test::rho_of_pixel(c, x, y) > 1.0) continue;
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
            m.validity[i] = 0;
            m.value[i] = static_cast<float>(scene.sky[static_cast<std::size_t>(m.cfa.color(x, y))]);
        }
    }
    const auto sun = c.direction_of_pixel(scene.centre_x_px - 0.5, scene.centre_y_px - 0.5);
    const int aureole_reach_px = 24;
    for (int y = static_cast<int>(scene.centre_y_px) - aureole_reach_px;
         y <= static_cast<int>(scene.centre_y_px) + aureole_reach_px; ++y) {
        for (int x = static_cast<int>(scene.centre_x_px) - aureole_reach_px;
             x <= static_cast<int>(scene.centre_x_px) + aureole_reach_px; ++x) {
            const auto d = c.direction_of_pixel(x, y);
            if (!d) continue;
            const double q = 0.5 / std::max(angular_distance_deg(*d, *sun), kDiscRadiusDeg);
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
            m.value[i] += static_cast<float>(scene.aureole * q * q *
                                             scene.disc_mean[static_cast<std::size_t>(m.cfa.color(x, y))]);
        }
    }
    const double reach_px = kDiscRadiusDeg * c.fisheye.radius_px / 90.0 * 1.6 + 2.0;
    constexpr int kSub = 32;
    for (int y = static_cast<int>(scene.centre_y_px - reach_px); y <= static_cast<int>(scene.centre_y_px + reach_px);
         ++y) {
        for (int x = static_cast<int>(scene.centre_x_px - reach_px);
             x <= static_cast<int>(scene.centre_x_px + reach_px); ++x) {
            double w = 0.0;
            for (int sy = 0; sy < kSub; ++sy) {
                for (int sx = 0; sx < kSub; ++sx) {
                    const auto d = c.direction_of_pixel(x + (sx + 0.5) / kSub - 0.5, y + (sy + 0.5) / kSub - 0.5);
                    if (d) w += limb_weight(angular_distance_deg(*d, *sun), scene.limb_u);
                }
            }
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
            m.value[i] +=
                static_cast<float>(scene.disc_mean[static_cast<std::size_t>(m.cfa.color(x, y))] * w / (kSub * kSub));
        }
    }
    return m;
}

struct BrightSite {
    int x = 0, y = 0;
    double value = 0.0;
};

BrightSite brightest_in(const MergedMosaic& m) {
    const auto it = std::max_element(m.value.begin(), m.value.end());
    const auto i = static_cast<std::size_t>(it - m.value.begin());
    return {static_cast<int>(i % static_cast<std::size_t>(m.width_px)),
            static_cast<int>(i / static_cast<std::size_t>(m.width_px)), *it};
}

// The sun at zenith_deg, placed on a whole pixel corner of the calibration's frame.
std::array<double, 2> corner_at_zenith(const Calibration& c, double zenith_deg) {
    const double r = c.fisheye.radius_px * zenith_deg / 90.0;
    return {std::floor(c.fisheye.center_x_px + r * 0.6), std::floor(c.fisheye.center_y_px + r * 0.8)};
}

struct Sweep {
    double recorded_min = 1e300, recorded_max = 0.0;
    double estimate_min = 1e300, estimate_max = 0.0;
    double stops(double lo, double hi) const { return std::log2(hi / lo); }
};

const std::array<double, 3> kHighSun{0.87e9, 1e9, 0.6e9};  // the simulator's high sun through the ND, camera RGB
const std::array<double, 3> kLowSun{1.6e9, 1e9, 0.4e9};    // a low, reddened sun: red is its brightest colour

// A disc of `colour` over the tests' sky at offsets `step` px apart over a whole 2x2 Bayer period
// from `at`.
std::vector<DiscScene> discs_over_a_bayer_period(std::array<double, 2> at, const std::array<double, 3>& colour,
                                                 double aureole, double step = 0.5) {
    std::vector<DiscScene> scenes;
    for (double oy = 0.0; oy < 2.0; oy += step) {
        for (double ox = 0.0; ox < 2.0; ox += step) {
            DiscScene scene;
            scene.centre_x_px = at[0] + ox;
            scene.centre_y_px = at[1] + oy;
            scene.disc_mean = colour;
            scene.sky = {6000.0, 9000.0, 8000.0};
            scene.aureole = aureole;
            scenes.push_back(scene);
        }
    }
    return scenes;
}

Sweep sweep(const Calibration& c, std::array<double, 2> at, const std::array<double, 3>& colour, double step) {
    Sweep s;
    for (const DiscScene& scene : discs_over_a_bayer_period(at, colour, DiscScene{}.aureole, step)) {
        const MergedMosaic m = render(c, scene);
        const BrightSite b = brightest_in(m);
        const auto e = estimate_disc_peak(m, c, b.x, b.y);
        EXPECT_TRUE(e.has_value());
        if (!e) continue;
        EXPECT_EQ(e->recorded_peak, b.value);
        s.recorded_min = std::min(s.recorded_min, b.value);
        s.recorded_max = std::max(s.recorded_max, b.value);
        s.estimate_min = std::min(s.estimate_min, e->centred_peak);
        s.estimate_max = std::max(s.estimate_max, e->centred_peak);
    }
    return s;
}

TEST(PlanningPeak, DiscSharesSumToOneAndTheCentredShareMatchesBruteForce) {
    for (const auto size : {std::array<int, 2>{600, 400}, std::array<int, 2>{1200, 800}}) {
        const Calibration c = test::synthetic_calibration(size[0], size[1]);
        for (const double zenith_deg : {0.0, 30.0, 80.0}) {
            const auto at = corner_at_zenith(c, zenith_deg);
            const SolarDiscImage d = solar_disc_image(c, at[0] + 0.3, at[1] + 0.7);
            double sum = 0.0;
            for (int y = static_cast<int>(at[1]) - 4; y <= static_cast<int>(at[1]) + 4; ++y) {
                for (int x = static_cast<int>(at[0]) - 4; x <= static_cast<int>(at[0]) + 4; ++x) {
                    sum += solar_disc_pixel_share(d, x, y);
                }
            }
            EXPECT_NEAR(sum, 1.0, 1e-9) << size[0] << " zenith " << zenith_deg;
            // Brute force: a disc of unit mean centred on a pixel, its centre pixel's value is its share
            // times the disc's area in px² (the sum of every pixel's value).
            DiscScene scene;
            scene.centre_x_px = at[0] + 0.5;
            scene.centre_y_px = at[1] + 0.5;
            scene.disc_mean = {1.0, 1.0, 1.0};
            scene.aureole = 0.0;
            const MergedMosaic m = render(c, scene);
            double total = 0.0;
            for (const float v : m.value) total += v;
            const BrightSite b = brightest_in(m);
            EXPECT_EQ(b.x, static_cast<int>(at[0]));
            EXPECT_NEAR(solar_disc_largest_pixel_share(solar_disc_image(c, scene.centre_x_px, scene.centre_y_px)),
                        b.value / total, 0.01)
                << size[0] << " zenith " << zenith_deg;
        }
    }
}

// 600x400: the disc (1.15 px) lands on one to four sites; the brightest of them jitters by up to two
// and a half stops with the offset, the estimate by a third of a stop, and never falls short of the
// brightest of those by more than a tenth of a stop (the plan's margin is an eighth).
TEST(PlanningPeak, UnresolvedDiscEstimateIsStableAndBoundsEveryOffsetsRecordedPeak) {
    const Calibration c = test::synthetic_calibration(600, 400);
    for (const auto& colour : {kHighSun, kLowSun}) {
        const Sweep s = sweep(c, corner_at_zenith(c, 30.0), colour, 0.5);
        EXPECT_GT(s.stops(s.recorded_min, s.recorded_max), 1.5);
        EXPECT_LT(s.stops(s.estimate_min, s.estimate_max), 0.35);
        EXPECT_GT(s.estimate_min, s.recorded_max * std::exp2(-0.1));
        EXPECT_LT(s.estimate_max, s.recorded_max * std::exp2(0.25));
    }
    const Sweep low = sweep(c, corner_at_zenith(c, 80.0), kHighSun, 0.5);
    EXPECT_LT(low.stops(low.estimate_min, low.estimate_max), 0.25);
    EXPECT_GT(low.estimate_min, low.recorded_max * std::exp2(-0.1));
}

// 1200x800: the disc (2.3 px) is fitted; its estimate is as good as fixed.
TEST(PlanningPeak, ResolvedDiscEstimateIsStableAndTight) {
    const Calibration c = test::synthetic_calibration(1200, 800);
    for (const double zenith_deg : {30.0, 80.0}) {
        for (const auto& colour : {kHighSun, kLowSun}) {
            const Sweep s = sweep(c, corner_at_zenith(c, zenith_deg), colour, 0.5);
            EXPECT_GT(s.stops(s.recorded_min, s.recorded_max), 0.4);
            EXPECT_LT(s.stops(s.estimate_min, s.estimate_max), 0.1);
            EXPECT_GT(s.estimate_min, s.recorded_max * 0.97);
            EXPECT_LT(s.estimate_max, s.recorded_max * 1.05);
        }
    }
}

// Full size (disc ~11 px): the estimate stays within a third of a stop of the recorded peak. The
// calibration is the full-size fisheye with its centre off this small mosaic (only the window matters).
TEST(PlanningPeak, FullSizeDiscEstimateStaysNearTheRecordedPeak) {
    Calibration c = test::synthetic_calibration(200, 200);
    c.fisheye.radius_px = 0.49 * 3744.0;
    const double r = c.fisheye.radius_px * 40.0 / 90.0;
    c.fisheye.center_x_px = 100.0 - 0.6 * r;
    c.fisheye.center_y_px = 100.0 - 0.8 * r;
    for (const auto& colour : {kHighSun, kLowSun}) {
        const Sweep s = sweep(c, {100.0, 100.0}, colour, 1.0);
        EXPECT_GT(s.estimate_min, s.recorded_max * 0.97);
        EXPECT_LT(s.estimate_max, s.recorded_min * std::exp2(0.3));
    }
}

DiscScene high_sun_over_blue_sky(double centre_x_px, double centre_y_px) {
    DiscScene scene;
    scene.centre_x_px = centre_x_px;
    scene.centre_y_px = centre_y_px;
    scene.disc_mean = kHighSun;
    scene.sky = {6000.0, 9000.0, 8000.0};
    return scene;
}

// The summary's peak is the estimate: a disc that straddled four sites plans as if centred on one
// (before, it planned from the straddling disc's brightest site, ~1.9 stops too dim), and the recorded
// brightest site stays reported beside it.
TEST(PlanningPeak, SummaryPeakPlansTheCentredDisc) {
    const Calibration c = test::synthetic_calibration(600, 400);
    const auto at = corner_at_zenith(c, 30.0);
    const DiscScene centred = high_sun_over_blue_sky(at[0] + 0.5, at[1] + 0.5);
    // The corner between a G, an R, a B and a G site:
    const DiscScene straddling = high_sun_over_blue_sky(at[0] + 1.0, at[1] + 1.0);
    const UtcTime t = UtcTime{} + std::chrono::hours(500000);
    const SkyRadianceSummary from_centred = summarize_for_planning(render(c, centred), c, t);
    const SkyRadianceSummary from_straddling = summarize_for_planning(render(c, straddling), c, t);
    EXPECT_LT(from_straddling.brightest_site_dn_per_exposure, 0.5 * from_centred.brightest_site_dn_per_exposure);
    EXPECT_GE(from_straddling.peak_dn_per_exposure, from_straddling.brightest_site_dn_per_exposure);
    EXPECT_GE(from_centred.peak_dn_per_exposure, from_centred.brightest_site_dn_per_exposure);
    EXPECT_GT(from_straddling.peak_dn_per_exposure, std::exp2(-0.15) * from_centred.brightest_site_dn_per_exposure);
    EXPECT_LT(from_straddling.peak_dn_per_exposure, std::exp2(0.25) * from_centred.brightest_site_dn_per_exposure);
    EXPECT_FALSE(from_straddling.peak_is_lower_bound);
}

// A disc saturated in every frame gives no estimate: its value is only a lower bound, and the summary
// says so (the strategy then plans the camera's shortest frame).
TEST(PlanningPeak, SaturatedDiscGivesNoEstimate) {
    const Calibration c = test::synthetic_calibration(600, 400);
    const auto at = corner_at_zenith(c, 30.0);
    MergedMosaic m = render(c, high_sun_over_blue_sky(at[0] + 1.0, at[1] + 1.0));
    const BrightSite b = brightest_in(m);
    m.validity[static_cast<std::size_t>(b.y) * 600 + static_cast<std::size_t>(b.x)] =
        static_cast<std::uint8_t>(Validity::saturated_all);
    EXPECT_FALSE(estimate_disc_peak(m, c, b.x, b.y).has_value());
    const SkyRadianceSummary s = summarize_for_planning(m, c, UtcTime{});
    EXPECT_TRUE(s.peak_is_lower_bound);
    EXPECT_EQ(s.peak_dn_per_exposure, s.brightest_site_dn_per_exposure);
    EXPECT_THROW(estimate_disc_peak(m, c, 600, 0), std::invalid_argument);
}

// A sky without any site above zero (a noise-free night) has no disc to look for: the summary is
// made without one.
TEST(PlanningPeak, ASkyWithNoSignalGivesASummaryWithoutADisc) {
    const Calibration c = test::synthetic_calibration(600, 400);
    DiscScene dark;
    dark.centre_x_px = 300.5;
    dark.centre_y_px = 200.5;
    dark.aureole = 0.0;
    const SkyRadianceSummary s = summarize_for_planning(render(c, dark), c, UtcTime{});
    EXPECT_EQ(s.brightest_site_dn_per_exposure, 0.0);
    EXPECT_EQ(s.peak_dn_per_exposure, 0.0);
}

// What develop() is given for a disc: the ephemeris pointing at it (the disc is resampled), and the
// sun below the horizon (each block keeps its own sites).
struct DevelopMetadata {
    ProbeMetadata with_sun, sun_down;
};
DevelopMetadata develop_metadata(const Calibration& c, const DiscScene& scene) {
    DevelopMetadata m;
    const auto sun = c.direction_of_pixel(scene.centre_x_px - 0.5, scene.centre_y_px - 0.5);
    EXPECT_TRUE(sun.has_value());
    if (sun) {
        m.with_sun.sun.azimuth_deg = sun->azimuth_deg;
        m.with_sun.sun.elevation_deg = m.with_sun.sun.apparent_elevation_deg = sun->elevation_deg;
    }
    m.sun_down = m.with_sun;
    m.sun_down.sun.elevation_deg = m.sun_down.sun.apparent_elevation_deg = -10.0;
    return m;
}

// A developed probe's RGB summed over the 25x25 blocks around the disc, in sites (four a block), less
// `level` per site.
std::array<double, 3> sum_around_disc(const Probe& p, const DiscScene& scene, const std::array<double, 3>& level) {
    std::array<double, 3> sum{0, 0, 0};
    const int bx = static_cast<int>(scene.centre_x_px / 2), by = static_cast<int>(scene.centre_y_px / 2);
    for (int j = by - 12; j <= by + 12; ++j) {
        for (int i = bx - 12; i <= bx + 12; ++i) {
            const float* rgb = &p.rgb_cd_m2[3 * (static_cast<std::size_t>(j) * static_cast<std::size_t>(p.width_px) +
                                                 static_cast<std::size_t>(i))];
            for (std::size_t ch = 0; ch < 3; ++ch) sum[ch] += 4.0 * (rgb[ch] - level[ch]);
        }
    }
    return sum;
}

// The developed disc's flux per colour (over its colour's mean radiance: its solid angle in sites,
// aureole included) at offsets half a site apart over a whole Bayer period, with the disc resampled
// (the ephemeris points at it) and without (the sun below the horizon: each block's own sites alone).
struct DevelopedDiscRange {
    std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{0, 0, 0};
    double luminance_lo = 1e300, luminance_hi = 0.0;  // resampled, Rec.709 weights
    std::array<double, 3> lo_plain{1e300, 1e300, 1e300}, hi_plain{0, 0, 0};
};

DevelopedDiscRange developed_disc_range(int width_px, int height_px, double aureole) {
    const Calibration c = test::synthetic_calibration(width_px, height_px);
    const auto at = corner_at_zenith(c, 30.0);
    DevelopedDiscRange r;
    for (const DiscScene& scene : discs_over_a_bayer_period(at, kHighSun, aureole)) {
        const MergedMosaic m = render(c, scene);
        const DevelopMetadata meta = develop_metadata(c, scene);
        for (const bool resampled : {true, false}) {
            const Probe p = develop(m, c, DemosaicMode::half_size, resampled ? meta.with_sun : meta.sun_down);
            const std::array<double, 3> flux = sum_around_disc(p, scene, scene.sky);
            if (resampled) {
                const Rgb w{0.2126, 0.7152, 0.0722};
                const double l = (w[0] * flux[0] + w[1] * flux[1] + w[2] * flux[2]) /
                                 (w[0] * kHighSun[0] + w[1] * kHighSun[1] + w[2] * kHighSun[2]);
                r.luminance_lo = std::min(r.luminance_lo, l);
                r.luminance_hi = std::max(r.luminance_hi, l);
            }
            for (std::size_t ch = 0; ch < 3; ++ch) {
                const double f = flux[ch] / kHighSun[ch];
                (resampled ? r.lo : r.lo_plain)[ch] = std::min((resampled ? r.lo : r.lo_plain)[ch], f);
                (resampled ? r.hi : r.hi_plain)[ch] = std::max((resampled ? r.hi : r.hi_plain)[ch], f);
            }
        }
    }
    return r;
}

// A disc a little over two sites across (a 1200x800 frame, no aureole): its luminance within 1% and each
// colour's flux within 2% wherever it lands, where the blocks' own sites alone swing them by tens of percent.
TEST(PlanningPeak, HalfSizeDevelopKeepsAResolvedDiscsFluxPerColourWhereverItLands) {
    const DevelopedDiscRange r = developed_disc_range(1200, 800, 0.0);
    EXPECT_LT(r.luminance_hi / r.luminance_lo, 1.01) << r.luminance_lo << ".." << r.luminance_hi;
    for (std::size_t ch = 0; ch < 3; ++ch) {
        EXPECT_LT(r.hi[ch] / r.lo[ch], 1.02) << "colour " << ch << ": " << r.lo[ch] << ".." << r.hi[ch];
        EXPECT_GT(r.hi_plain[ch] / r.lo_plain[ch], 1.2) << "colour " << ch << ": the block's own sites alone";
        EXPECT_NEAR(r.lo[ch] / r.lo[1], 1.0, 0.02) << "colour " << ch;  // the same disc in every colour
    }
}

// A disc of about one site (600x400): its colour comes from its aureole, so a few percent remain, against
// a factor of up to a hundred from the blocks' own sites.
TEST(PlanningPeak, HalfSizeDevelopKeepsAnUnresolvedDiscsFluxWithinAFewPercent) {
    const DevelopedDiscRange r = developed_disc_range(600, 400, 1.25e-3);
    for (std::size_t ch = 0; ch < 3; ++ch) {
        EXPECT_LT(r.hi[ch] / r.lo[ch], 1.08) << "colour " << ch << ": " << r.lo[ch] << ".." << r.hi[ch];
        EXPECT_GT(r.hi_plain[ch] / r.lo_plain[ch], 2.0) << "colour " << ch << ": the block's own sites alone";
    }
}

// The window's background is the sky's in every colour wherever the disc lands: the outermost ring of
// the odd window misses one of the Bayer tile's four sites, and a colour left dark there would count
// its sky as the disc's.
TEST(PlanningPeak, TheWindowsBackgroundIsTheSkysInEveryColour) {
    for (const auto size : {std::array<int, 2>{600, 400}, std::array<int, 2>{1200, 800}}) {
        const Calibration c = test::synthetic_calibration(size[0], size[1]);
        for (const DiscScene& scene : discs_over_a_bayer_period(corner_at_zenith(c, 30.0), kHighSun, 0.0)) {
            const MergedMosaic m = render(c, scene);
            const BrightSite b = brightest_in(m);
            const auto e = estimate_disc_peak(m, c, b.x, b.y);
            ASSERT_TRUE(e.has_value());
            for (std::size_t ch = 0; ch < 3; ++ch) {
                EXPECT_NEAR(e->background[ch], scene.sky[ch], 1e-3 * scene.sky[ch])
                    << size[0] << "x" << size[1] << " disc at " << scene.centre_x_px << ", " << scene.centre_y_px
                    << " colour " << ch;
            }
        }
    }
}

// A disc dimmed fifty times by a cloud it shines through (600x400, unresolved). The cloud's glow hides
// its aureole: a site holds about 1% of the disc's flux, the glow brightens by 4% a site toward the
// cloud's edge and is read with 12% noise, as a short frame reads it. No colour can be fitted to that
// aureole; the disc takes the colour of the cloud around it (the sun's, scattered) and its luminance
// stays within 10% of the truth wherever it lands.
TEST(PlanningPeak, HalfSizeDevelopKeepsADiscBehindACloudWithinTenPercent) {
    const Calibration c = test::synthetic_calibration(600, 400);
    std::array<double, 3> dimmed{};
    for (std::size_t ch = 0; ch < 3; ++ch) dimmed[ch] = kHighSun[ch] / 50.0;
    const Rgb w{0.2126, 0.7152, 0.0722};
    std::mt19937 rng(7);
    std::normal_distribution<double> noise(0.0, 0.12);
    std::vector<double> glow_noise(static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px));
    for (double& v : glow_noise) v = noise(rng);
    double worst = 0.0;
    for (DiscScene scene : discs_over_a_bayer_period(corner_at_zenith(c, 30.0), {1.0, 1.0, 1.0}, 0.0)) {
        scene.sky = {0.0, 0.0, 0.0};
        double area_sites = 0.0;  // the disc's solid angle in sites: a disc of unit radiance's sum
        for (const float v : render(c, scene).value) area_sites += v;
        scene.disc_mean = dimmed;
        MergedMosaic with_disc = render(c, scene);
        MergedMosaic cloud_only = with_disc;
        for (int y = 0; y < c.height_px; ++y) {
            for (int x = 0; x < c.width_px; ++x) {
                const std::size_t i =
                    static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
                if (with_disc.validity[i] == static_cast<std::uint8_t>(Validity::outside_image)) continue;
                const double edge = std::max(0.0, 1.0 + 0.04 * (x - scene.centre_x_px));
                const auto glow = static_cast<float>(
                    0.012 * dimmed[static_cast<std::size_t>(with_disc.cfa.color(x, y))] * edge * (1.0 + glow_noise[i]));
                with_disc.value[i] += glow;
                cloud_only.value[i] = glow;
            }
        }
        const DevelopMetadata meta = develop_metadata(c, scene);
        const std::array<double, 3> with =
            sum_around_disc(develop(with_disc, c, DemosaicMode::half_size, meta.with_sun), scene, scene.sky);
        const std::array<double, 3> without =
            sum_around_disc(develop(cloud_only, c, DemosaicMode::half_size, meta.sun_down), scene, scene.sky);
        double luminance = 0.0, truth = 0.0;
        for (std::size_t ch = 0; ch < 3; ++ch) {
            luminance += w[ch] * (with[ch] - without[ch]);
            truth += w[ch] * dimmed[ch] * area_sites;
        }
        worst = std::max(worst, std::abs(luminance / truth - 1.0));
        EXPECT_NEAR(luminance / truth, 1.0, 0.10) << "disc at " << scene.centre_x_px << ", " << scene.centre_y_px;
    }
    RecordProperty("worst_luminance_error", std::to_string(worst));
}

// The brightest site the next probe's disc cannot reach, as the summary predicts it from the probe
// before: at least every such site of the next disc wherever it lands (a Bayer period of sub-pixel
// offsets, a pixel and a half away along both axes: the sun's motion in a minute or two), and far
// below the disc's peak (the plan's frames between them need cover nothing but the disc).
void expect_beyond_disc_bounds_the_next_discs_surroundings(int width_px, int height_px) {
    SCOPED_TRACE(std::to_string(width_px) + "x" + std::to_string(height_px));
    const Calibration c = test::synthetic_calibration(width_px, height_px);
    const auto at = corner_at_zenith(c, 30.0);
    const SkyRadianceSummary s =
        summarize_for_planning(render(c, high_sun_over_blue_sky(at[0] + 0.3, at[1] + 0.6)), c, UtcTime{});
    ASSERT_GT(s.beyond_disc_dn_per_exposure, s.high_dn_per_exposure);
    EXPECT_LT(s.beyond_disc_dn_per_exposure, s.peak_dn_per_exposure / 64.0);
    // The zone's sites: those within the disc's larger semi-axis plus a pixel of its centre.
    const SolarDiscImage seen = solar_disc_image(c, at[0] + 0.3, at[1] + 0.6);
    const double zone_px = std::max(seen.radial_semi_axis_px, seen.tangential_semi_axis_px) + 1.0;
    EXPECT_NEAR(static_cast<double>(s.disc_zone_sites), std::numbers::pi * zone_px * zone_px,
                2.0 * std::numbers::pi * zone_px + 2.0);
    double nearest_ratio = 0.0;  // the next discs' brightest unreachable site over the prediction
    for (double oy = 0.0; oy < 3.5; oy += 0.5) {
        for (double ox = 0.0; ox < 3.5; ox += 0.5) {
            const DiscScene next = high_sun_over_blue_sky(at[0] + ox, at[1] + oy);
            const MergedMosaic m = render(c, next);
            const SolarDiscImage disc = solar_disc_image(c, next.centre_x_px, next.centre_y_px);
            // A site the disc reaches: its centre within the larger semi-axis plus half a diagonal.
            const double reach_px = std::max(disc.radial_semi_axis_px, disc.tangential_semi_axis_px) + std::sqrt(0.5);
            double unreachable = 0.0;
            for (int y = 0; y < m.height_px; ++y) {
                for (int x = 0; x < m.width_px; ++x) {
                    if (m.validity_at(x, y) == Validity::outside_image) continue;
                    if (std::hypot(x + 0.5 - next.centre_x_px, y + 0.5 - next.centre_y_px) <= reach_px) continue;
                    unreachable = std::max(unreachable, static_cast<double>(m.value_at(x, y)));
                }
            }
            nearest_ratio = std::max(nearest_ratio, unreachable / s.beyond_disc_dn_per_exposure);
        }
    }
    EXPECT_LE(nearest_ratio, 1.0);
    EXPECT_GT(nearest_ratio, 0.25) << "the prediction lies more than two stops above every next disc's surroundings";
}

TEST(PlanningPeak, BeyondTheDiscBoundsTheNextDiscsSurroundingsUnresolved) {
    expect_beyond_disc_bounds_the_next_discs_surroundings(600, 400);
}

TEST(PlanningPeak, BeyondTheDiscBoundsTheNextDiscsSurroundingsResolved) {
    expect_beyond_disc_bounds_the_next_discs_surroundings(1200, 800);
}

// namespace skyprobe
}  // namespace
}  // namespace skyprobe
