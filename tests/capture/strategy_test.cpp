// Exposure strategies on scripted frame responses: the camera's answer to each request is decided
// by a two-number scene (the dimmest and the brightest sky radiance, in DN per unit exposure
// factor), so every expected sequence below can be worked out by hand from the pseudo-code.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace skyprobe {
namespace {

CameraCapabilities standard_camera(bool av = true) {
    CameraCapabilities caps;
    caps.shutter_speeds_s = standard_shutter_speeds_s(1.0 / 8000, 30.0);
    caps.f_numbers = standard_f_numbers(2.8, 22.0);
    caps.isos = {100, 200, 400, 800};
    caps.aperture_priority = av;
    caps.width_px = 64;
    caps.height_px = 64;
    return caps;
}

// Sky radiance range of a scripted scene, DN above black per unit exposure factor.
struct Scene {
    double low;                           // the dimmest sky pixel
    double high;                          // the brightest (sun included)
    double metered_shutter_s = 1.0 / 60;  // what the camera's Av meter answers at f/4
    // The Av frame reads as a metered one (its centre-weighted mean at the software meter's target),
    // as a working meter's does; false: it reads what the scene gives at metered_shutter_s (a body
    // that accepts Av but does not meter).
    bool meter_works = true;
};

FrameAnalysis judge(const Scene& scene, const ExposureSettings& s, const ExposureThresholds& t) {
    const double e = exposure_factor(s);
    FrameAnalysis a;
    a.sky_pixels = 1000;
    a.saturated = scene.high * e >= t.saturated_dn;
    a.underexposed = scene.low * e < t.underexposed_dn;
    a.saturated_pixels = a.saturated ? 100 : 0;
    a.underexposed_pixels = a.underexposed ? 100 : 0;
    a.saturated_sky_fraction = a.saturated ? 0.1 : 0.0;
    a.underexposed_sky_fraction = a.underexposed ? 0.1 : 0.0;
    return a;
}

struct Taken {
    ExposureSettings settings;
    std::string reason;
    bool metered = false;  // asked in aperture priority
};

// Drives a strategy against the scene the way the pipeline does: next, capture, analyse, observe.
std::vector<Taken> run(ExposureStrategy& strategy, const Scene& scene, const CameraCapabilities& caps,
                       const ExposureThresholds& thresholds = {}, int white_level_dn = 16380) {
    std::vector<Taken> taken;
    while (auto planned = strategy.next()) {
        const auto& r = planned->request;
        EXPECT_NE(std::find(caps.f_numbers.begin(), caps.f_numbers.end(), r.f_number), caps.f_numbers.end())
            << "f/" << r.f_number << " is not one of the camera's";
        if (r.shutter_s) {
            EXPECT_NE(std::find(caps.shutter_speeds_s.begin(), caps.shutter_speeds_s.end(), *r.shutter_s),
                      caps.shutter_speeds_s.end())
                << *r.shutter_s << " s is not one of the camera's";
        } else {
            EXPECT_TRUE(caps.aperture_priority) << "Av requested from a camera without it";
        }
        RawFrame frame;
        frame.width_px = 16;
        frame.height_px = 16;
        frame.white_level_dn = white_level_dn;
        frame.settings = {r.f_number, r.shutter_s.value_or(scene.metered_shutter_s), r.iso};
        // Uniform frame at the scene's low radiance, for software metering; a working Av meter's
        // frame at its target.
        const bool metered_frame = !r.shutter_s && scene.meter_works;
        const double dn =
            metered_frame ? kSoftwareMeterTargetFraction * white_level_dn
                          : std::min(static_cast<double>(white_level_dn), scene.low * exposure_factor(frame.settings));
        frame.cfa_dn.assign(256, static_cast<std::uint16_t>(std::lround(dn)));
        taken.push_back({frame.settings, planned->reason, !r.shutter_s.has_value()});
        strategy.observe(frame, judge(scene, frame.settings, thresholds));
        if (taken.size() > 40) {
            ADD_FAILURE() << "the strategy does not terminate";
            break;
        }
    }
    return taken;
}

struct Expected {
    double f_number;
    double shutter_s;
    const char* reason;
};

void expect_sequence(const std::vector<Taken>& taken, const std::vector<Expected>& expected) {
    std::string shot;
    for (const auto& t : taken)
        shot += " f/" + std::to_string(t.settings.f_number) + " " + std::to_string(t.settings.shutter_s) + " s";
    ASSERT_EQ(taken.size(), expected.size()) << "shot:" << shot;
    for (std::size_t i = 0; i < expected.size(); ++i) {
        SCOPED_TRACE("frame " + std::to_string(i));
        EXPECT_DOUBLE_EQ(taken[i].settings.f_number, expected[i].f_number);
        EXPECT_DOUBLE_EQ(taken[i].settings.shutter_s, expected[i].shutter_s);
        EXPECT_EQ(taken[i].reason, expected[i].reason);
        EXPECT_EQ(taken[i].settings.iso, 100);
    }
}

bool has_flag(const ExposureStrategy& s, const std::string& flag) {
    const auto f = s.flags();
    return std::find(f.begin(), f.end(), flag) != f.end();
}

std::unique_ptr<ExposureStrategy> paper(const CameraCapabilities& caps, const StrategyLimits& limits = {}) {
    return make_strategy("paper", caps, limits, std::nullopt, UtcTime{});
}

// Metered 1/60 s at f/4 is exposure factor 1/960. Thresholds 500 / 9000.
TEST(PaperStrategy, NeitherDarkNorBrightTakesOnlyTheMeteringFrame) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    const auto taken = run(*s, {480000.0 * 1.01, 8.0e6}, caps);
    expect_sequence(taken, {{4, 1.0 / 60, "meter"}});
    EXPECT_TRUE(taken[0].metered);
    EXPECT_TRUE(s->flags().empty());
}

TEST(PaperStrategy, DarkOnlyGoesLongerAtF4InStepsOfEight) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    // 1/8 s (factor 1/128) leaves the low sky at 156 DN; 1 s (1/16) lifts it to 1250.
    const auto taken = run(*s, {20000.0, 1.0e5}, caps);
    // Ideal 8/60 s snaps to 1/8, ideal 64/60 s to 1 s.
    expect_sequence(taken, {{4, 1.0 / 60, "meter"}, {4, 1.0 / 8, "underexposed"}, {4, 1.0, "underexposed"}});
    EXPECT_TRUE(s->flags().empty());
}

TEST(PaperStrategy, BrightOnlySwitchesToF16AtTwiceTheMeteredTime) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    // A sun at 1.5e10 saturates until f/16 1/8000 s (7324 DN). Ideal 1/15360 s is outside the
    // camera's range: the clamp to 1/8000 still adds 2 stops, so it is taken.
    const auto taken = run(*s, {1.0e6, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0 / 60, "meter"},
                            {16, 1.0 / 30, "saturated"},
                            {16, 1.0 / 250, "saturated"},
                            {16, 1.0 / 2000, "saturated"},
                            {16, 1.0 / 8000, "saturated"}});
    EXPECT_TRUE(s->flags().empty());
}

TEST(PaperStrategy, BothLoopsRunDarkFirstThenBrightFromImageA) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    const auto taken = run(*s, {20000.0, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0 / 60, "meter"},
                            {4, 1.0 / 8, "underexposed"},
                            {4, 1.0, "underexposed"},
                            {16, 1.0 / 30, "saturated"},
                            {16, 1.0 / 250, "saturated"},
                            {16, 1.0 / 2000, "saturated"},
                            {16, 1.0 / 8000, "saturated"}});
    EXPECT_TRUE(s->flags().empty());
}

TEST(PaperStrategy, MaxExposureEndsTheDarkLoopAndFlagsShadows) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    // Nothing reaches 500 DN: after 1 s the ideal 8.5 s is clamped to max_exposure_s = 2 s, one
    // stop more (taken); the next clamp adds nothing, so the loop ends.
    const auto taken = run(*s, {10.0, 1.0e5}, caps);
    expect_sequence(
        taken,
        {{4, 1.0 / 60, "meter"}, {4, 1.0 / 8, "underexposed"}, {4, 1.0, "underexposed"}, {4, 2.0, "underexposed"}});
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));
    EXPECT_FALSE(has_flag(*s, "sun_clipped"));
}

TEST(PaperStrategy, ShortestShutterEndsTheBrightLoopAndFlagsTheSun) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    const auto taken = run(*s, {1.0e6, 1.0e12}, caps);
    expect_sequence(taken, {{4, 1.0 / 60, "meter"},
                            {16, 1.0 / 30, "saturated"},
                            {16, 1.0 / 250, "saturated"},
                            {16, 1.0 / 2000, "saturated"},
                            {16, 1.0 / 8000, "saturated"}});
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
    EXPECT_FALSE(has_flag(*s, "shadows_underexposed"));
}

TEST(PaperStrategy, FrameLimitCutsTheSequenceAndSaysWhatIsMissing) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    const auto taken = run(*s, {10.0, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0 / 60, "meter"},
                            {4, 1.0 / 8, "underexposed"},
                            {4, 1.0, "underexposed"},
                            {4, 2.0, "underexposed"},
                            {16, 1.0 / 30, "saturated"},
                            {16, 1.0 / 250, "saturated"},
                            {16, 1.0 / 2000, "saturated"}});
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
    EXPECT_TRUE(has_flag(*s, "frame_limit_reached"));
}

TEST(PaperStrategy, MeteredTimeLongerThanTheLimitTakesNoDarkFrame) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    Scene night{0.01, 10.0, 4.0};  // Av chose 4 s: already beyond max_exposure_s
    const auto taken = run(*s, night, caps);
    expect_sequence(taken, {{4, 4.0, "meter"}});
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));
}

// A camera whose shutter speeds are 0.7 stops apart (2^(0.7k − 14) s): ×8 never lands on a listed
// value, so tracking the snapped time instead of the ideal one would drift by a fraction of a stop
// per frame. From the metered 2^−7 s the ideal times are 2^−4, 2^−1, 2^2 s, which snap to
// 2^−4.2, 2^−0.7 and 2^2.1 s (re-snapping from the snapped 2^−4.2 would give 2^−1.4 s instead).
TEST(PaperStrategy, SnappingIsAccountedForInTheSpacing) {
    CameraCapabilities caps = standard_camera();
    caps.shutter_speeds_s.clear();
    for (int k = 0; k <= 26; ++k) caps.shutter_speeds_s.push_back(std::exp2(0.7 * k - 14.0));
    StrategyLimits limits;
    limits.max_exposure_s = 16.0;
    auto s = paper(caps, limits);
    Scene scene{500.0 / (std::exp2(2.0) / 16.0), 1.0, std::exp2(0.7 * 10 - 14.0)};
    const auto taken = run(*s, scene, caps);
    ASSERT_EQ(taken.size(), 4u);
    const double expected_log2[] = {-7.0, -4.2, -0.7, 2.1};
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(std::log2(taken[i].settings.shutter_s), expected_log2[i], 1e-9) << i;
    // On average the frames stay 3 stops apart.
    EXPECT_NEAR((std::log2(taken[3].settings.shutter_s) - std::log2(taken[0].settings.shutter_s)) / 3.0, 3.03, 0.01);
}

TEST(PaperStrategy, WithoutAvTheCameraIsMeteredInSoftware) {
    const auto caps = standard_camera(/*av=*/false);
    auto s = paper(caps);
    // The trial at f/4 1/60 s sees a uniform 4096 DN; the meter wants 12.5% of 16380 = 2047.5 DN,
    // half the exposure: 1/120 s, which the camera lists as 1/125. That frame is imageA; the sun
    // then needs the f/16 loop from 2/125 s (snapped 1/60).
    const double low = 4096.0 * 960.0;
    const auto taken = run(*s, {low, 1.5e10}, caps);
    ASSERT_GE(taken.size(), 3u);
    EXPECT_FALSE(taken[0].metered);
    EXPECT_EQ(taken[0].reason, "meter_trial");
    EXPECT_DOUBLE_EQ(taken[0].settings.shutter_s, 1.0 / 60);
    EXPECT_EQ(taken[1].reason, "meter");
    EXPECT_DOUBLE_EQ(taken[1].settings.shutter_s, 1.0 / 125);
    EXPECT_EQ(taken[2].reason, "saturated");
    EXPECT_DOUBLE_EQ(taken[2].settings.f_number, 16.0);
    EXPECT_DOUBLE_EQ(taken[2].settings.shutter_s, 1.0 / 60);
    for (const auto& t : taken) EXPECT_FALSE(t.metered);
}

TEST(PaperStrategy, SoftwareMeterReusesTheTrialWhenItIsAlreadyRight) {
    const auto caps = standard_camera(/*av=*/false);
    auto s = paper(caps);
    const double low = 2047.5 * 960.0;  // the trial lands on the target
    const auto taken = run(*s, {low, 1.0e6}, caps);
    expect_sequence(taken, {{4, 1.0 / 60, "meter_trial"}});
}

// A body that accepts Av but exposes at its shortest shutter: its "metering" frame reads almost
// nothing. The frame is recognised from its own mean, and the software meter's trials find the
// exposure from the measured ratio; ×8 steps from 1/8000 s would take four frames to get there.
TEST(PaperStrategy, AMeteringFrameFarFromMidGreyIsMeteredInSoftware) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    Scene scene{16000.0, 5.0e4, 1.0 / 8000};
    scene.meter_works = false;
    const auto taken = run(*s, scene, caps);
    ASSERT_GE(taken.size(), 3u);
    EXPECT_TRUE(taken[0].metered);
    EXPECT_DOUBLE_EQ(taken[0].settings.shutter_s, 1.0 / 8000);
    // 16000 · 1/128000 = 0.125 DN: lost in the noise, so the trial jumps 64× (1/125 s: 8 DN, still
    // below 0.2% of the range), then 64× again (1/2 s: 500 DN), and meters from that: 2047.5 DN at
    // 2.05 s, within max_exposure_s as 2 s.
    EXPECT_EQ(taken[1].reason, "meter_trial");
    EXPECT_DOUBLE_EQ(taken[1].settings.shutter_s, 1.0 / 125);
    EXPECT_EQ(taken[2].reason, "meter_trial");
    EXPECT_DOUBLE_EQ(taken[2].settings.shutter_s, 0.5);
    ASSERT_EQ(taken.size(), 4u);
    EXPECT_EQ(taken[3].reason, "meter");
    EXPECT_DOUBLE_EQ(taken[3].settings.shutter_s, 2.0);
    for (std::size_t i = 1; i < taken.size(); ++i) EXPECT_FALSE(taken[i].metered);
    EXPECT_TRUE(s->flags().empty());
}

TEST(PaperStrategy, AMeteringFrameWithinEightStopsOfMidGreyIsTrusted) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    // The Av frame reads 2047.5 / 4 DN: two stops dark (a meter fooled by a bright cloud), still imageA.
    Scene scene{2047.5 / 4 * 960.0, 1.0e6, 1.0 / 60};
    scene.meter_works = false;
    expect_sequence(run(*s, scene, caps), {{4, 1.0 / 60, "meter"}});
    // Seven stops dark (the sun's glare in a working meter): the paper's ×8 loop takes it from there.
    auto glare = paper(caps);
    Scene dark{2047.5 / 128 * 960.0, 1.0e6, 1.0 / 60};
    dark.meter_works = false;
    const auto taken = run(*glare, dark, caps);
    ASSERT_GE(taken.size(), 2u);
    EXPECT_EQ(taken[0].reason, "meter");
    EXPECT_EQ(taken[1].reason, "underexposed");
}

TEST(FixedStrategy, ShootsTable31SnappedToTheCamera) {
    const auto caps = standard_camera();
    auto s = make_strategy("fixed", caps, {}, std::nullopt, UtcTime{});
    const auto taken = run(*s, {1.0e3, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0, "table_3_1"},
                            {4, 1.0 / 4, "table_3_1"},
                            {4, 1.0 / 30, "table_3_1"},
                            {16, 1.0 / 15, "table_3_1"},
                            {16, 1.0 / 125, "table_3_1"},
                            {16, 1.0 / 1000, "table_3_1"},
                            {16, 1.0 / 8000, "table_3_1"}});
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));  // 1e3 · 1/16 = 62 DN in the 1 s frame
    EXPECT_FALSE(has_flag(*s, "sun_clipped"));
}

TEST(FixedStrategy, FlagsASunTooBrightForTheShortestFrame) {
    const auto caps = standard_camera();
    auto s = make_strategy("fixed", caps, {}, std::nullopt, UtcTime{});
    run(*s, {1.0e6, 1.0e11}, caps);
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
    EXPECT_FALSE(has_flag(*s, "shadows_underexposed"));
}

TEST(Bracket1Strategy, CoversTheWholeRangeOneStopApart) {
    const auto caps = standard_camera();
    auto s = make_strategy("bracket1", caps, {}, std::nullopt, UtcTime{});
    const auto taken = run(*s, {1.0e3, 1.0e10}, caps);
    // f/16 1/8000 s (factor 4.9e-7) to f/4 2 s (0.125): 18 stops, 19 frames.
    ASSERT_EQ(taken.size(), 19u);
    EXPECT_DOUBLE_EQ(taken.front().settings.f_number, 16.0);
    EXPECT_DOUBLE_EQ(taken.front().settings.shutter_s, 1.0 / 8000);
    EXPECT_DOUBLE_EQ(taken.back().settings.f_number, 4.0);
    EXPECT_DOUBLE_EQ(taken.back().settings.shutter_s, 2.0);
    for (std::size_t i = 1; i < taken.size(); ++i) {
        const double step = std::log2(exposure_factor(taken[i].settings) / exposure_factor(taken[i - 1].settings));
        EXPECT_NEAR(step, 1.0, 0.35) << i;
    }
}

TEST(MakeStrategy, UnknownNameListsTheAllowedOnes) {
    try {
        make_strategy("hdr", standard_camera(), {}, std::nullopt, UtcTime{});
        FAIL() << "no exception";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("fixed, paper, predictive, bracket1"), std::string::npos);
    }
}

TEST(MakeStrategy, RejectsInconsistentLimits) {
    StrategyLimits limits;
    limits.thresholds.saturated_dn = 400;
    EXPECT_THROW(make_strategy("paper", standard_camera(), limits, std::nullopt, UtcTime{}), std::invalid_argument);
    limits = {};
    limits.max_exposure_s = 1e-5;  // no shutter speed of the camera is that short
    EXPECT_THROW(make_strategy("paper", standard_camera(), limits, std::nullopt, UtcTime{}), std::invalid_argument);
}

// --- predictive --------------------------------------------------------------------------------

const UtcTime kNow = UtcTime{} + std::chrono::hours(24 * 365 * 56);

SkyRadianceSummary summary_of(const Scene& scene, double peak, UtcTime at) {
    SkyRadianceSummary s;
    s.captured_at = at;
    s.low_dn_per_exposure = scene.low;
    s.high_dn_per_exposure = scene.high;
    s.peak_dn_per_exposure = peak;
    return s;
}

// The plan's headroom at both ends (the default limits').
const double kMarginStops = StrategyLimits{}.predictive_margin_stops;
// What the camera's 1/3-stop shutter steps can add to a gap between two frames.
constexpr double kSnapStops = 1.0 / 3.0 + 0.01;

std::unique_ptr<ExposureStrategy> predictive(const std::optional<SkyRadianceSummary>& previous,
                                             const StrategyLimits& limits = {}) {
    return make_strategy("predictive", standard_camera(), limits, previous, kNow);
}

// The frames of a sequence with the shortest and the longest exposure.
const Taken& shortest_of(const std::vector<Taken>& taken) {
    return *std::min_element(taken.begin(), taken.end(), [](const Taken& a, const Taken& b) {
        return exposure_factor(a.settings) < exposure_factor(b.settings);
    });
}
const Taken& longest_of(const std::vector<Taken>& taken) {
    return *std::max_element(taken.begin(), taken.end(), [](const Taken& a, const Taken& b) {
        return exposure_factor(a.settings) < exposure_factor(b.settings);
    });
}
double stops_between(const Taken& from, const Taken& to) {
    return std::log2(exposure_factor(to.settings) / exposure_factor(from.settings));
}

TEST(PredictiveStrategy, PlansTheFewestFramesFromTheSummary) {
    const auto caps = standard_camera();
    // Sky from 4e5 to 2e6, sun 1.5e10, an eighth of a stop of margin at both ends. The sky block:
    // one frame keeps 2e6 under 9000/2^0.125 (factor 4.13e-3, snapped to f/4 1/15 s) and already
    // lifts 4e5 to the noise target 9000/8 = 1125 DN (1651 DN). The sun block: from there to the
    // factor that keeps the sun under 9000/2^0.125 (5.5e-7) is 12.9 stops, in gaps of at most 3.92
    // stops (the 4.17-stop valid window less the margin at both edges): 4 even gaps of 3.2 stops,
    // f/16 1/8, 1/80, 1/800 s, and the sun's limit (1/7100 s) taken no longer: 1/8000 s. 5 frames;
    // with 3-stop gaps all the way (as `paper` goes) it would be 6.
    const Scene scene{4.0e5, 1.5e10};
    auto s = predictive(summary_of({4.0e5, 2.0e6}, 1.5e10, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, scene, caps);
    expect_sequence(taken, {{4, 1.0 / 15, "plan"},
                            {16, 1.0 / 8, "plan"},
                            {16, 1.0 / 80, "plan"},
                            {16, 1.0 / 800, "plan"},
                            {16, 1.0 / 8000, "plan"}});
    for (const auto& t : taken) EXPECT_FALSE(t.metered);
    // The first frame holds the whole sky, 4e5 to 2e6, at the noise target.
    EXPECT_FALSE(judge({4.0e5, 2.0e6}, taken.front().settings, {}).saturated);
    EXPECT_GE(scene.low * exposure_factor(taken.front().settings), 9000.0 / 8.0);
    // Every radiance between the sky and the sun has a valid sample: adjacent windows overlap.
    for (std::size_t i = 2; i < taken.size(); ++i) {
        EXPECT_LE(-stops_between(taken[i - 1], taken[i]), std::log2(9000.0 / 500.0) - 2 * kMarginStops + kSnapStops)
            << i;
    }
    // and the sun block spans more than 3 stops a gap: 13.1 stops in 4.
    EXPECT_GT(-stops_between(taken.front(), taken.back()), 3.0 * static_cast<double>(taken.size() - 1));
    EXPECT_FALSE(judge(scene, shortest_of(taken).settings, {}).saturated);
    EXPECT_TRUE(s->flags().empty());
    // `paper` takes 6: its metering frame, one dark frame, four f/16 frames.
    auto reference = paper(caps);
    EXPECT_EQ(run(*reference, scene, caps).size(), 6u);
}

// Sky from 2e4 to 2e6 (the bulk at their geometric mean, 2e5), sun 1.5e10. Planned: the sky block
// from 4.13e-3 (2e6 under 9000/2^0.125) to the noise target's 0.056 (2e4 at 1125 DN) needs 2 gaps of
// 3 stops, which reach 2.2 stops beyond the target: the block sits up to that much lower where it
// spares a sun frame. The sun block's 12.9 stops down to 5.5e-7 take 4 gaps of at most 3.92 stops
// from 4.13e-3, 3 from 1.1 stops lower: f/16 1/2 s (1.9e-3), f/4 1/4 s, 2 s (0.125, the longest
// allowed; 2e4 at 2500 DN); f/16 1/30, 1/500 s and the sun's limit taken no longer, 1/8000 s. The
// window of a frame at E is centred at sqrt(500·9000)/E = 2121/E: nearest 2e5 is f/4 1/4 s (0.53
// stops off).
const SkyRadianceSummary kWideSky = summary_of({2.0e4, 2.0e6}, 1.5e10, kNow - std::chrono::minutes(1));

TEST(PredictiveStrategy, ShootsFirstTheFrameThatHoldsTheSkysBulkThenTowardTheShadowsThenTheSun) {
    const auto caps = standard_camera();
    auto s = predictive(kWideSky);
    const auto taken = run(*s, {2.0e4, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0 / 4, "plan"},
                            {4, 2.0, "plan"},
                            {16, 1.0 / 2, "plan"},
                            {16, 1.0 / 30, "plan"},
                            {16, 1.0 / 500, "plan"},
                            {16, 1.0 / 8000, "plan"}});
    // The first frame holds the bulk of the sky: 2e5 lands inside [500, 9000] DN.
    const Scene bulk{2.0e5, 2.0e5};
    EXPECT_FALSE(judge(bulk, taken[0].settings, {}).saturated);
    EXPECT_FALSE(judge(bulk, taken[0].settings, {}).underexposed);
    EXPECT_TRUE(s->flags().empty());
}

// kWideSky where the previous probe saw nothing beyond its disc's zone above 2e7 (the aureole): the
// sun block ends at the frame that holds 2e7 under saturation with the margin (4.13e-4, one gap below
// the sky block) and the disc gets a frame of its own at its limit, 9.6 stops further: between the
// two lie only the sites the disc reaches. A frame fewer than the sun block down to the disc.
// A summary that knows what lies beyond its disc's zone, and how many sites the zone holds (judge()
// reports 100 sites saturated in a saturated frame: by default, only the disc).
SkyRadianceSummary with_beyond_disc(SkyRadianceSummary s, double beyond_disc_dn_per_exposure,
                                    std::uint64_t disc_zone_sites = 100) {
    s.beyond_disc_dn_per_exposure = beyond_disc_dn_per_exposure;
    s.disc_zone_sites = disc_zone_sites;
    return s;
}
const SkyRadianceSummary kWideSkyWithAureole = with_beyond_disc(kWideSky, 2.0e7);

TEST(PredictiveStrategy, GivesTheDiscAFrameOfItsOwnBelowWhatLiesBeyondIt) {
    const auto caps = standard_camera();
    const Scene scene{2.0e4, 1.5e10};
    auto s = predictive(kWideSkyWithAureole);
    const auto taken = run(*s, scene, caps);
    auto without = predictive(kWideSky);
    EXPECT_EQ(taken.size() + 1, run(*without, scene, caps).size());
    ASSERT_EQ(taken.size(), 5u);
    for (const auto& t : taken) EXPECT_EQ(t.reason, "plan");
    const Taken& aureole = taken[taken.size() - 2];
    const Taken& disc = taken.back();
    EXPECT_LE(2.0e7 * exposure_factor(aureole.settings),
              9000.0 * std::exp2(-kMarginStops + 0.17));  // the camera's snapping
    EXPECT_GE(2.0e7 * exposure_factor(aureole.settings), 500.0);
    EXPECT_GT(-stops_between(aureole, disc), 4.17);  // wider than a valid window
    EXPECT_FALSE(judge(scene, disc.settings, {}).saturated);
    EXPECT_DOUBLE_EQ(disc.settings.shutter_s, 1.0 / 8000);
    EXPECT_GE(scene.low * exposure_factor(longest_of(taken).settings), 9000.0 / 8.0);  // the noise target
    EXPECT_TRUE(s->flags().empty());
}

// The same plan under a cloud that hides the disc: the sun block's last frame saturates nothing, so the
// disc's frame is not taken.
TEST(PredictiveStrategy, SkipsTheDiscsOwnFrameWhenTheDiscIsHidden) {
    const auto caps = standard_camera();
    const Scene hidden{2.0e4, 1.5e7};
    auto s = predictive(kWideSkyWithAureole);
    const auto taken = run(*s, hidden, caps);
    ASSERT_EQ(taken.size(), 4u);
    EXPECT_FALSE(judge(hidden, shortest_of(taken).settings, {}).saturated);
    EXPECT_GT(exposure_factor(shortest_of(taken).settings), 1e-4);
    EXPECT_TRUE(s->flags().empty());
}

// The same plan where the frame before the disc's own saturates more sites than the disc's zone holds
// (a cloud the sun lights): the gap down to the disc is filled at the sun block's gap.
TEST(PredictiveStrategy, FillsTheGapAboveTheDiscsFrameWhenMoreThanTheDiscSaturates) {
    const auto caps = standard_camera();
    const Scene scene{2.0e4, 1.5e10};
    auto s = predictive(with_beyond_disc(kWideSky, 2.0e7, 50));
    const auto taken = run(*s, scene, caps);
    auto without = predictive(kWideSky);
    // The sun block is filled from where it stood (the plan without the disc's frame lays its blocks
    // for the whole span, a frame fewer here).
    EXPECT_EQ(taken.size(), run(*without, scene, caps).size() + 1);
    ASSERT_EQ(taken.size(), 7u);
    for (std::size_t i = 3; i < taken.size(); ++i) {
        EXPECT_LE(-stops_between(taken[i - 1], taken[i]), std::log2(9000.0 / 500.0) - 2 * kMarginStops + 0.15) << i;
    }
    EXPECT_DOUBLE_EQ(taken.back().settings.shutter_s, 1.0 / 8000);
    EXPECT_FALSE(judge(scene, taken.back().settings, {}).saturated);
    EXPECT_TRUE(s->flags().empty());
}

TEST(PredictiveStrategy, FrameLimitSaysWhichEndIsMissing) {
    const auto caps = standard_camera();
    StrategyLimits limits;
    limits.max_frames = 4;
    auto s = predictive(kWideSky, limits);
    auto taken = run(*s, {2.0e4, 1.5e10}, caps);
    // Six frames do not fit in four: the noise target gives way to the underexposure rule (2e4 above
    // 545 DN at 0.027, 2.7 stops above the sky's bright end), a sky block of two 3 stops apart: f/4
    // 1/15 s and 0.53 s (taken at 0.5 s, which still lifts 2e4 to 625 DN). The bulk (f/4 1/15 s, 1.35
    // stops off 2e5), the shadows, then toward the sun until the limit: the sun still saturates
    // f/16 1/80 s.
    expect_sequence(taken, {{4, 1.0 / 15, "plan"}, {4, 0.5, "plan"}, {16, 1.0 / 8, "plan"}, {16, 1.0 / 80, "plan"}});
    EXPECT_TRUE(has_flag(*s, "frame_limit_reached"));
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
    EXPECT_FALSE(has_flag(*s, "shadows_underexposed"));
    // Two frames: the bulk and the shadows' frame, which lifts the low sky; the sun is missing.
    limits.max_frames = 2;
    s = predictive(kWideSky, limits);
    taken = run(*s, {2.0e4, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0 / 15, "plan"}, {4, 0.5, "plan"}});
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
    EXPECT_FALSE(has_flag(*s, "shadows_underexposed"));
    // One frame: both ends are missing.
    limits.max_frames = 1;
    s = predictive(kWideSky, limits);
    taken = run(*s, {2.0e4, 1.5e10}, caps);
    expect_sequence(taken, {{4, 1.0 / 15, "plan"}});
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));
}

TEST(PredictiveStrategy, SkipsTheShorterFramesWhenTheSunIsHidden) {
    const auto caps = standard_camera();
    // Planned for a visible sun (5 frames, PlansTheFewestFramesFromTheSummary); now a cloud hides it
    // and the sky spans only 4e5 to 2e6. The first frame is neither saturated nor underexposed, and
    // already holds the sky at the noise target: none of the four shorter frames is taken.
    const Scene now{4.0e5, 2.0e6};
    auto s = predictive(summary_of({4.0e5, 2.0e6}, 1.5e10, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, now, caps);
    ASSERT_EQ(taken.size(), 1u);
    EXPECT_FALSE(judge(now, taken[0].settings, {}).saturated);
    EXPECT_GE(now.low * exposure_factor(taken[0].settings), 9000.0 / 8.0);
    EXPECT_TRUE(s->flags().empty());
}

TEST(PredictiveStrategy, OvercastNeedsOneFrameAndNoMeter) {
    const auto caps = standard_camera();
    const Scene scene{4.0e4, 2.0e5};  // 2.3 stops of sky, no sun
    auto s = predictive(summary_of(scene, 2.0e5, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, scene, caps);
    ASSERT_EQ(taken.size(), 1u);
    EXPECT_EQ(taken[0].reason, "plan");
    const auto a = judge(scene, taken[0].settings, {});
    EXPECT_FALSE(a.saturated);
    EXPECT_FALSE(a.underexposed);
}

// The sky's error is shot-noise limited, so a plan gives every frame as much light as its window
// allows: the rounding slack goes to the long end, never to the sun's frame, and a single frame
// sits just under saturation for the brightest sky rather than midway in its window.
TEST(PredictiveStrategy, GivesEveryFrameAsMuchLightAsItsWindowAllows) {
    const auto caps = standard_camera();
    const double margin = std::exp2(kMarginStops);
    const double saturation_limit_dn = 9000.0 / margin;
    // Sky 7.7e4–2e6, sun 1e9: 10.79 stops from the sun's limit to where the dim sky meets its target,
    // planned as 10.84 (two sun gaps of 3.92 stops under a sky block lowered 1.13 stops, then one of
    // 3): the slack goes to the long end.
    const Scene sunny{7.7e4, 1.0e9};
    auto s = predictive(summary_of({7.7e4, 2.0e6}, 1.0e9, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, sunny, caps);
    const double sun_dn = sunny.high * exposure_factor(shortest_of(taken).settings);
    EXPECT_LT(sun_dn, 9000.0);
    EXPECT_GT(sun_dn, saturation_limit_dn * std::exp2(-kSnapStops)) << "the slack went to the sun's frame";
    // Overcast, one frame: the brightest sky just under the limit, not at the window's middle 0.7 stop lower.
    const Scene overcast{4.0e4, 2.0e5};
    auto o = predictive(summary_of(overcast, 2.0e5, kNow - std::chrono::minutes(1)));
    const auto one = run(*o, overcast, caps);
    ASSERT_EQ(one.size(), 1u);
    const double bright_dn = overcast.high * exposure_factor(one[0].settings);
    EXPECT_LT(bright_dn, 9000.0);
    EXPECT_GT(bright_dn, saturation_limit_dn * std::exp2(-kSnapStops));
}

// Sky 2e4–2e5 (3.3 stops), no sun. One frame keeps 2e5 under 9000/2^0.125 (factor 0.0413, f/4
// 0.6 s) and lifts 2e4 to 750 DN: above the underexposure rule's 500·2^0.125 = 545, but below
// 9000/8 = 1125, the best sample every pixel between two frames 3 stops apart gets. The noise
// target adds the frame that lifts the dim sky to it: f/4 2 s (3 stops longer, capped at 2 s).
const SkyRadianceSummary kThreeStopSky = summary_of({2.0e4, 2.0e5}, 2.0e5, kNow - std::chrono::minutes(1));
constexpr double kNoiseTargetDn = 9000.0 / 8.0;

TEST(PredictiveStrategy, LiftsTheDimSkyToTheNoiseTargetNotJustAboveUnderexposure) {
    const auto caps = standard_camera();
    const Scene scene{2.0e4, 2.0e5};
    auto s = predictive(kThreeStopSky);
    const auto taken = run(*s, scene, caps);
    expect_sequence(taken, {{4, 0.6, "plan"}, {4, 2.0, "plan"}});
    EXPECT_GE(scene.low * exposure_factor(longest_of(taken).settings), kNoiseTargetDn);
    EXPECT_FALSE(judge(scene, shortest_of(taken).settings, {}).saturated);
    EXPECT_TRUE(s->flags().empty());
    // Without the target (at 4 stops below saturation it is under the underexposure rule's 545 DN)
    // the plan is the one frame, which leaves the dim sky at 750 DN.
    StrategyLimits without;
    without.predictive_shadow_target_stops_below_saturation = 4.0;
    auto old = predictive(kThreeStopSky, without);
    const auto one = run(*old, scene, caps);
    expect_sequence(one, {{4, 0.6, "plan"}});
    EXPECT_LT(scene.low * exposure_factor(one[0].settings), kNoiseTargetDn);
    EXPECT_FALSE(judge(scene, one[0].settings, {}).underexposed);
}

TEST(PredictiveStrategy, KeepsTheNoiseFrameWhenTheFirstFrameComesOutAsThePlanExpected) {
    const auto caps = standard_camera();
    // Sky 1.4e4–2e5: the first frame (f/4 0.6 s) puts 1.4e4 at 525 DN, above underexposed_dn (so the
    // summary expects no underexposure) but under its margin (545) and the target (1125). The frame
    // comes out just so: as expected, so the noise target's 2 s frame is still taken. Had the summary
    // expected underexposure there, a frame without any would mean a brighter sky than planned.
    const Scene scene{1.4e4, 2.0e5};
    auto s = predictive(summary_of(scene, 2.0e5, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, scene, caps);
    expect_sequence(taken, {{4, 0.6, "plan"}, {4, 2.0, "plan"}});
    EXPECT_FALSE(judge(scene, taken[0].settings, {}).underexposed);
    EXPECT_TRUE(s->flags().empty());
}

TEST(PredictiveStrategy, TheNoiseTargetScalesWithTheThresholds) {
    const auto caps = standard_camera();
    const Scene scene{2.0e4, 2.0e5};
    // Saturation at 4500 DN: the same sky in one frame (f/4 0.3 s, factor 0.01875 under 4500/2^0.125)
    // leaves 2e4 at 375 DN, above 250·2^0.125 = 273 but below 4500/8 = 562.5: a second frame again.
    StrategyLimits limits;
    limits.thresholds.underexposed_dn = 250;
    limits.thresholds.saturated_dn = 4500;
    auto s = predictive(kThreeStopSky, limits);
    const auto taken = run(*s, scene, caps, limits.thresholds);
    ASSERT_EQ(taken.size(), 2u);
    EXPECT_GE(scene.low * exposure_factor(longest_of(taken).settings), 4500.0 / 8.0);
    EXPECT_FALSE(judge(scene, shortest_of(taken).settings, limits.thresholds).saturated);
    // Two stops below saturation instead of three: the dim sky planned at 1125 DN, not 562.5.
    limits.predictive_shadow_target_stops_below_saturation = 2.0;
    auto higher = predictive(kThreeStopSky, limits);
    const auto longer = run(*higher, scene, caps, limits.thresholds);
    ASSERT_EQ(longer.size(), 2u);
    EXPECT_GE(scene.low * exposure_factor(longest_of(longer).settings), 4500.0 / 4.0);
}

TEST(PredictiveStrategy, TheNoiseTargetStopsAtMaxExposureWithoutAFlag) {
    const auto caps = standard_camera();
    const Scene scene{2.0e4, 2.0e5};
    // The target wants f/4 0.9 s (factor 0.05625); max_exposure_s allows 0.8 s. The dim sky is
    // short of the target (1000 DN) but not underexposed: the plan stops at the cap, and a noise
    // target missed is no `shadows_underexposed`.
    StrategyLimits limits;
    limits.max_exposure_s = 0.8;
    auto s = predictive(kThreeStopSky, limits);
    const auto taken = run(*s, scene, caps);
    expect_sequence(taken, {{4, 0.6, "plan"}, {4, 0.8, "plan"}});
    EXPECT_LT(scene.low * exposure_factor(longest_of(taken).settings), kNoiseTargetDn);
    EXPECT_TRUE(s->flags().empty());
}

TEST(StrategyLimits, ValidationNamesTheNoiseTargetField) {
    for (const double bad : {0.0, -1.0, 16.5, std::nan("")}) {
        StrategyLimits limits;
        limits.predictive_shadow_target_stops_below_saturation = bad;
        try {
            limits.validate();
            FAIL() << "accepted " << bad;
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find("predictive_shadow_target_stops_below_saturation"), std::string::npos)
                << e.what();
        }
        EXPECT_THROW(predictive(kThreeStopSky, limits), std::invalid_argument);
    }
    StrategyLimits edge;
    edge.predictive_shadow_target_stops_below_saturation = 16.0;
    EXPECT_NO_THROW(edge.validate());
}

TEST(PredictiveStrategy, OverTheFrameBudgetTheNoiseTargetGivesWayFirst) {
    const auto caps = standard_camera();
    // kWideSky's sky under a sun of 4e9 takes 6 frames: a sky block of 3 (the noise target's frame
    // at the top) and a sun block of 3, 11 stops down to 2.1e-6. In 5, the sky block keeps 2: its top
    // lifts 2e4 above the underexposure rule (545 DN) but not to the noise target (1125 DN), and the
    // sun keeps every frame it needs.
    const Scene scene{2.0e4, 4.0e9};
    const SkyRadianceSummary wide_sky_dimmer_sun = summary_of({2.0e4, 2.0e6}, 4.0e9, kNow - std::chrono::minutes(1));
    StrategyLimits limits;
    limits.max_frames = 5;
    auto s = predictive(wide_sky_dimmer_sun, limits);
    const auto taken = run(*s, scene, caps);
    ASSERT_EQ(taken.size(), 5u);
    for (const auto& t : taken) EXPECT_EQ(t.reason, "plan");
    const double dim_dn = scene.low * exposure_factor(longest_of(taken).settings);
    EXPECT_GE(dim_dn, 500.0 * std::exp2(kMarginStops));
    EXPECT_LT(dim_dn, 9000.0 / 8.0);
    EXPECT_FALSE(judge(scene, shortest_of(taken).settings, {}).saturated);
    EXPECT_TRUE(s->flags().empty());
    // With its 6, the noise target is met.
    auto full = predictive(wide_sky_dimmer_sun);
    const auto all = run(*full, scene, caps);
    EXPECT_EQ(all.size(), 6u);
    EXPECT_GE(scene.low * exposure_factor(longest_of(all).settings), 9000.0 / 8.0);
}

TEST(PredictiveStrategy, ExtendsShorterWhenTheSunComesOut) {
    const auto caps = standard_camera();
    // Planned for an overcast sky (one frame, f/4 0.6 s); now the sun is out at 1.5e10. Between the
    // sky's bright end and the sun only the disc and what it lights need a sample, so the frames go
    // down at the sun block's gap (3.92 stops, the valid window less the margin at both edges):
    // f/16 0.8, 1/20, 1/320, 1/5000 s, and 1/8000 s (a clamp) holds the sun. In 3-stop steps, as
    // `paper` goes, it would take a frame more.
    const Scene now{4.0e4, 1.5e10};
    auto s = predictive(summary_of({4.0e4, 2.0e5}, 2.0e5, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, now, caps);
    ASSERT_EQ(taken.size(), 6u);
    EXPECT_EQ(taken[0].reason, "plan");
    for (std::size_t i = 1; i < taken.size(); ++i) EXPECT_EQ(taken[i].reason, "saturated") << i;
    EXPECT_FALSE(judge(now, taken.back().settings, {}).saturated);
    for (std::size_t i = 2; i < taken.size(); ++i) {
        const double step = -stops_between(taken[i - 1], taken[i]);
        EXPECT_GE(step, 0.3) << i;  // the last may be a clamp to 1/8000 s
        EXPECT_LE(step, std::log2(9000.0 / 500.0) - 2 * kMarginStops + kSnapStops) << i;
    }
    EXPECT_TRUE(has_flag(*s, "plan_extended"));
    EXPECT_FALSE(has_flag(*s, "sun_clipped"));
}

TEST(PredictiveStrategy, ExtendsLongerWhenTheSkyDarkens) {
    const auto caps = standard_camera();
    // Planned as one frame (2.3 stops of sky: its low end sits above the noise target too).
    const Scene now{1.3e4, 6.5e4};  // three times darker than planned
    auto s = predictive(summary_of({4.0e4, 2.0e5}, 2.0e5, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, now, caps);
    ASSERT_GE(taken.size(), 2u);
    EXPECT_EQ(taken.back().reason, "underexposed");
    EXPECT_FALSE(judge(now, taken.back().settings, {}).underexposed);
    EXPECT_TRUE(has_flag(*s, "plan_extended"));
}

TEST(PredictiveStrategy, ShadowsUnderexposedWhenEvenTheLongestAllowedFrameIsDarkThenTheSunSide) {
    const auto caps = standard_camera();
    // Planned for a sky of 4e4 to 2e6 (f/4 1/15 s, 0.5 s, and four f/16 frames down to the sun), but
    // the low sky has dimmed to 1e3: f/4 0.5 s leaves it at 31 DN, and the extension stops at f/4 2 s
    // (the longest allowed, 125 DN), so the probe says so; the sun's side follows.
    auto s = predictive(summary_of({4.0e4, 2.0e6}, 1.5e10, kNow - std::chrono::minutes(1)));
    const auto taken = run(*s, {1.0e3, 1.5e10}, caps);
    ASSERT_EQ(taken.size(), 7u);
    EXPECT_DOUBLE_EQ(taken[1].settings.shutter_s, 0.5);
    EXPECT_DOUBLE_EQ(taken[2].settings.shutter_s, 2.0);
    EXPECT_EQ(taken[2].reason, "underexposed");
    EXPECT_DOUBLE_EQ(taken.back().settings.shutter_s, 1.0 / 8000);
    EXPECT_TRUE(has_flag(*s, "plan_extended"));
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));
    EXPECT_FALSE(has_flag(*s, "sun_clipped"));
}

TEST(PredictiveStrategy, SkipsPlannedFramesTheSkyNoLongerNeeds) {
    const auto caps = standard_camera();
    // Planned for a sky down to 2e3; the dim part has brightened to 2e5.
    const Scene now{2.0e5, 1.5e10};
    const auto previous = summary_of({2.0e3, 2.0e6}, 1.5e10, kNow - std::chrono::minutes(1));
    auto planned = predictive(previous);
    const auto full = run(*planned, {2.0e3, 1.5e10}, caps);
    auto s = predictive(previous);
    const auto taken = run(*s, now, caps);
    EXPECT_LT(taken.size(), full.size());
    EXPECT_FALSE(judge(now, longest_of(taken).settings, {}).underexposed);
    EXPECT_FALSE(judge(now, shortest_of(taken).settings, {}).saturated);
    EXPECT_FALSE(has_flag(*s, "plan_extended"));
}

// The plan's margin (an eighth of a stop) is less than half a camera step (1/6 stop): at the
// nearest listed shutter, a scene exactly as the summary says would for some brightnesses saturate
// the sun in the plan's shortest frame, or leave the dim sky underexposed in its longest, and take
// an extension frame. Swept over two stops in twelfths of a stop (finer than the camera's steps),
// such a scene takes the planned frames only: the sun's frame is taken no longer than planned, and
// the longest no shorter than the dim sky needs. The second sky is 144/2^(2·margin) = 121 times
// brighter at its bright end than at its dim end, so the longest of its two frames, 3 stops above
// the shortest, puts the dim sky exactly at the underexposure rule's 545 DN (the noise target set
// below it): no slack is left there.
TEST(PredictiveStrategy, TheCamerasSnappingTakesNoneOfTheMargin) {
    const auto caps = standard_camera();
    StrategyLimits coverage_only;
    coverage_only.predictive_shadow_target_stops_below_saturation = 4.5;
    for (int i = 0; i < 24; ++i) {
        // Down from a sun the camera's shortest frame just holds (1/8000 s at f/16).
        const double k = std::exp2(-i / 12.0);
        const Scene sunny{4.0e5 * k, 1.5e10 * k};
        auto s = predictive(summary_of({sunny.low, 2.0e6 * k}, sunny.high, kNow - std::chrono::minutes(1)));
        const auto taken = run(*s, sunny, caps);
        for (const auto& t : taken) EXPECT_EQ(t.reason, "plan") << "sun " << sunny.high;
        EXPECT_FALSE(judge(sunny, shortest_of(taken).settings, {}).saturated) << "sun " << sunny.high;
        EXPECT_TRUE(s->flags().empty()) << "sun " << sunny.high;

        const Scene wide{2.0e4 * k, 2.0e4 * k * 144.0 / std::exp2(2 * kMarginStops)};
        auto w = predictive(summary_of(wide, wide.high, kNow - std::chrono::minutes(1)), coverage_only);
        const auto frames = run(*w, wide, caps);
        ASSERT_EQ(frames.size(), 2u) << "sky " << wide.low;
        for (const auto& t : frames) EXPECT_EQ(t.reason, "plan") << "sky " << wide.low;
        EXPECT_FALSE(judge(wide, longest_of(frames).settings, {}).underexposed) << "sky " << wide.low;
        EXPECT_TRUE(w->flags().empty()) << "sky " << wide.low;
    }
}

TEST(PredictiveStrategy, SunClippedWhenEvenTheShortestPlannedFrameSaturates) {
    const auto caps = standard_camera();
    auto previous = summary_of({2.0e5, 2.0e6}, 1.0e11, kNow - std::chrono::minutes(1));
    previous.peak_is_lower_bound = true;
    auto s = predictive(previous);
    const auto taken = run(*s, {2.0e5, 1.0e12}, caps);
    EXPECT_DOUBLE_EQ(shortest_of(taken).settings.shutter_s, 1.0 / 8000);
    EXPECT_DOUBLE_EQ(shortest_of(taken).settings.f_number, 16.0);
    EXPECT_TRUE(has_flag(*s, "sun_clipped"));
}

TEST(PredictiveStrategy, FallsBackToPaperWithoutASummary) {
    const auto caps = standard_camera();
    const Scene scene{20000.0, 1.5e10};
    auto s = predictive(std::nullopt);
    auto reference = paper(caps);
    const auto taken = run(*s, scene, caps);
    const auto expected = run(*reference, scene, caps);
    ASSERT_EQ(taken.size(), expected.size());
    EXPECT_TRUE(taken[0].metered);
    for (std::size_t i = 0; i < taken.size(); ++i) EXPECT_EQ(taken[i].settings, expected[i].settings);
    EXPECT_TRUE(has_flag(*s, "fell_back_to_paper"));
    EXPECT_EQ(s->name(), "predictive");
}

TEST(PredictiveStrategy, FallsBackAfterALongGapButNotAShortOne) {
    const auto caps = standard_camera();
    const Scene scene{4.0e4, 2.0e5};
    auto stale = predictive(summary_of(scene, 2.0e5, kNow - std::chrono::minutes(11)));
    EXPECT_TRUE(run(*stale, scene, caps).front().metered);
    EXPECT_TRUE(has_flag(*stale, "fell_back_to_paper"));
    auto fresh = predictive(summary_of(scene, 2.0e5, kNow - std::chrono::minutes(9)));
    EXPECT_FALSE(run(*fresh, scene, caps).front().metered);
    EXPECT_FALSE(has_flag(*fresh, "fell_back_to_paper"));
    StrategyLimits limits;
    limits.predictive_max_gap = std::chrono::minutes(5);  // configurable
    auto configured = predictive(summary_of(scene, 2.0e5, kNow - std::chrono::minutes(9)), limits);
    EXPECT_TRUE(has_flag(*configured, "fell_back_to_paper"));
    auto invalid = predictive(SkyRadianceSummary{});
    EXPECT_TRUE(has_flag(*invalid, "fell_back_to_paper"));
}

// A 12-bit camera (white level 4095): the thresholds scale to 125 / 2250 DN. The scene is the one
// of PlansTheFewestFramesFromTheSummary in this camera's DN (a quarter of them).
const Scene kTwelveBitScene{1.0e5, 3.75e9};

TEST(PredictiveStrategy, PlansWithThresholdsScaledToTheCamerasWhiteLevel) {
    const auto caps = standard_camera();
    auto previous = summary_of({1.0e5, 5.0e5}, 3.75e9, kNow - std::chrono::minutes(1));
    previous.white_level_dn = 4095;
    auto s = predictive(previous);
    const ExposureThresholds scaled = ExposureThresholds{}.scaled_to(4095);
    const auto taken = run(*s, kTwelveBitScene, caps, scaled, 4095);
    ASSERT_EQ(taken.size(), 5u);  // as PlansTheFewestFramesFromTheSummary: the noise target scales too, 2250/8 DN
    for (const auto& t : taken) EXPECT_EQ(t.reason, "plan");
    EXPECT_FALSE(judge(kTwelveBitScene, shortest_of(taken).settings, scaled).saturated);
    EXPECT_FALSE(judge(kTwelveBitScene, longest_of(taken).settings, scaled).underexposed);
    EXPECT_FALSE(has_flag(*s, "plan_extended"));  // unscaled, the shortest frame would saturate at 2250 DN
}

std::vector<ExposureSettings> settings_of(const std::vector<Taken>& taken) {
    std::vector<ExposureSettings> all;
    for (const auto& t : taken) all.push_back(t.settings);
    return all;
}

// A summary that does not say which camera, shot by a 12-bit one (the strategy replans after its
// first frame), beside the same summary told the camera's white level from the start.
struct TwelveBitRun {
    std::unique_ptr<ExposureStrategy> strategy;
    std::vector<Taken> taken;
    std::vector<Taken> planned_for_twelve_bits;
};

TwelveBitRun on_a_twelve_bit_camera(const SkyRadianceSummary& unknown) {
    const auto caps = standard_camera();
    const ExposureThresholds scaled = ExposureThresholds{}.scaled_to(4095);
    TwelveBitRun r;
    r.strategy = predictive(unknown);
    r.taken = run(*r.strategy, kTwelveBitScene, caps, scaled, 4095);
    auto known = unknown;
    known.white_level_dn = 4095;
    auto reference = predictive(known);
    r.planned_for_twelve_bits = run(*reference, kTwelveBitScene, caps, scaled, 4095);
    return r;
}

std::vector<ExposureSettings> after_the_first(const std::vector<Taken>& taken) {
    auto settings = settings_of(taken);
    settings.erase(settings.begin());
    return settings;
}

TEST(PredictiveStrategy, ReplansWhenTheFirstFrameRevealsAnotherWhiteLevel) {
    // The summary does not say which camera: the plan assumes the reference 16380, whose bulk frame
    // is f/4 1/4 s. The 12-bit camera's first frame saturates the bright sky (its thresholds are a
    // quarter). The frames after it are the plan for 4095 from the start, every one shorter than the
    // first: its sky frame f/4 1/15 s (2 stops under the first) and its sun block; the first frame
    // reaches beyond them toward the shadows and needs nothing longer. All planned, none an extension.
    const auto unknown = summary_of({1.0e5, 5.0e5}, 3.75e9, kNow - std::chrono::minutes(1));
    ASSERT_EQ(unknown.white_level_dn, 0);
    const TwelveBitRun r = on_a_twelve_bit_camera(unknown);
    const auto& [s, taken, planned_for_twelve_bits] = r;
    const ExposureThresholds scaled = ExposureThresholds{}.scaled_to(4095);
    expect_sequence(planned_for_twelve_bits, {{4, 1.0 / 15, "plan"},
                                              {16, 1.0 / 8, "plan"},
                                              {16, 1.0 / 80, "plan"},
                                              {16, 1.0 / 800, "plan"},
                                              {16, 1.0 / 8000, "plan"}});
    EXPECT_DOUBLE_EQ(taken.front().settings.shutter_s, 1.0 / 4);
    EXPECT_EQ(after_the_first(taken), settings_of(planned_for_twelve_bits));
    for (const auto& t : taken) EXPECT_EQ(t.reason, "plan");
    EXPECT_TRUE(judge(kTwelveBitScene, taken.front().settings, scaled).saturated);
    EXPECT_FALSE(judge(kTwelveBitScene, taken.front().settings, scaled).underexposed);
    EXPECT_FALSE(judge(kTwelveBitScene, taken.back().settings, scaled).saturated);
    EXPECT_FALSE(has_flag(*s, "sun_clipped"));
    EXPECT_FALSE(has_flag(*s, "plan_extended"));
}

// As above with the aureole known (nothing beyond the disc's zone above 2.5e7): the plan for 4095 ends
// its sun block at the aureole and gives the disc a frame of its own, and the replan after the first
// frame shoots exactly that plan's frames, the disc's included.
TEST(PredictiveStrategy, AReplanKeepsTheDiscsOwnFrame) {
    const TwelveBitRun r = on_a_twelve_bit_camera(
        with_beyond_disc(summary_of({1.0e5, 5.0e5}, 3.75e9, kNow - std::chrono::minutes(1)), 2.5e7));
    const auto& [s, taken, planned_for_twelve_bits] = r;
    ASSERT_GE(planned_for_twelve_bits.size(), 2u);
    const Taken& disc = planned_for_twelve_bits.back();
    EXPECT_GT(-stops_between(planned_for_twelve_bits[planned_for_twelve_bits.size() - 2], disc), 4.17);
    EXPECT_EQ(after_the_first(taken), settings_of(planned_for_twelve_bits));
    for (const auto& t : taken) EXPECT_EQ(t.reason, "plan");
    EXPECT_FALSE(judge(kTwelveBitScene, taken.back().settings, ExposureThresholds{}.scaled_to(4095)).saturated);
    EXPECT_FALSE(has_flag(*s, "sun_clipped"));
    EXPECT_FALSE(has_flag(*s, "plan_extended"));
}

TEST(PredictiveStrategy, AReplanWhoseFirstFrameIsOneOfTheNewPlansTakesNoFrameMore) {
    const auto caps = standard_camera();
    // A camera at 15400 (6% under the summary's 16380): the new plan's factors are 0.09 stops
    // shorter, and its bright-end frame snaps to the first frame's f/4 1/15 s. The first frame
    // stands in for it, and the frames after it are the rest of the new plan: five frames, as
    // planned for 15400 from the start.
    const double k = 15400.0 / 16380.0;
    const Scene scene{4.0e5 * k, 1.5e10 * k};
    auto previous = summary_of({4.0e5 * k, 2.0e6 * k}, 1.5e10 * k, kNow - std::chrono::minutes(1));
    previous.white_level_dn = 16380;
    auto s = predictive(previous);
    const ExposureThresholds scaled = ExposureThresholds{}.scaled_to(15400);
    const auto taken = run(*s, scene, caps, scaled, 15400);
    previous.white_level_dn = 15400;
    auto reference = predictive(previous);
    const auto planned_for_it = run(*reference, scene, caps, scaled, 15400);
    ASSERT_EQ(planned_for_it.size(), 5u);
    EXPECT_EQ(settings_of(taken), settings_of(planned_for_it));
    EXPECT_TRUE(s->flags().empty());
}

TEST(PredictiveStrategy, OverTheFrameBudgetAReplanGivesUpTheNoiseTargetFirst) {
    const auto caps = standard_camera();
    // A 12-bit camera behind a summary that does not say so (planned at 16380), sky 1e4–5e5 and sun
    // 3.75e9 in its DN. The plan for 4095 is f/4 1/15 s and f/4 0.5 s (the dim sky at the noise
    // target 2250/8 = 281 DN: 312) and a sun block of 4; the first frame, f/4 1/4 s, is not one of
    // them and leaves the dim sky at 156 DN: above the underexposure rule (125·2^0.125 = 136), under
    // the target.
    const Scene scene{1.0e4, 3.75e9};
    const auto unknown = summary_of({1.0e4, 5.0e5}, 3.75e9, kNow - std::chrono::minutes(1));
    const ExposureThresholds scaled = ExposureThresholds{}.scaled_to(4095);
    // Seven frames fit the default budget of 7: every planned frame is taken and the noise target
    // is met (a plan that merely fills the budget keeps its noise frame).
    auto s = predictive(unknown);
    const auto taken = run(*s, scene, caps, scaled, 4095);
    expect_sequence(taken, {{4, 1.0 / 4, "plan"},
                            {4, 0.5, "plan"},
                            {4, 1.0 / 15, "plan"},
                            {16, 1.0 / 8, "plan"},
                            {16, 1.0 / 80, "plan"},
                            {16, 1.0 / 800, "plan"},
                            {16, 1.0 / 8000, "plan"}});
    EXPECT_GE(scene.low * exposure_factor(longest_of(taken).settings), 2250.0 / 8.0);
    EXPECT_TRUE(s->flags().empty());
    // In six, the noise target gives way (the first frame already clears the underexposure rule)
    // and the plan's sky block sits 1.1 stops lower to spare a sun frame: f/16 1/2 s (5e5 at 977 DN)
    // and f/4 1/4 s, which the first frame stands in for, then the sun block's three gaps. Five
    // frames; nothing is clipped or cut.
    StrategyLimits six;
    six.max_frames = 6;
    auto tight = predictive(unknown, six);
    const auto fewer = run(*tight, scene, caps, scaled, 4095);
    expect_sequence(fewer, {{4, 1.0 / 4, "plan"},
                            {16, 1.0 / 2, "plan"},
                            {16, 1.0 / 30, "plan"},
                            {16, 1.0 / 500, "plan"},
                            {16, 1.0 / 8000, "plan"}});
    const double dim_dn = scene.low * exposure_factor(longest_of(fewer).settings);
    EXPECT_GE(dim_dn, 125.0 * std::exp2(kMarginStops));
    EXPECT_LT(dim_dn, 2250.0 / 8.0);
    EXPECT_FALSE(judge(scene, shortest_of(fewer).settings, scaled).saturated);
    EXPECT_TRUE(tight->flags().empty());
}

TEST(PredictiveStrategy, AReplanLaysASideAgainWhereTheFrameTakenWouldWidenItsGap) {
    // A camera with shutter speeds a tenth of a stop apart, so frames land where they are planned.
    CameraCapabilities caps = standard_camera();
    caps.shutter_speeds_s.clear();
    for (int k = 0; k <= 180; ++k) caps.shutter_speeds_s.push_back(std::exp2(0.1 * k - 13.0));
    // Sky 1e5–2e6, sun 6.5e9: the sun block's 11.7 stops from the sky's bright end take 3 gaps there,
    // so the sky block stays at the bright end. The summary says 15000 but the camera is at 16380:
    // the new plan is 0.13 stops longer than the old, whose first frame (the sky's bright end) now
    // sits just under the new plan's bright-end frame. The new plan's sky block is that frame and
    // one exactly 3 stops above it (which lifts the dim sky past the noise target, 1125 DN). After
    // the first frame that longer frame would be more than 3 stops away; shooting the new
    // bright-end frame as well would repeat the first within a fifth of a stop. Laid again from
    // the first frame, the sky block's longer frame sits 3 stops above it: as many frames as the
    // new plan, every gap within its block's.
    const Scene scene{1.0e5, 6.5e9};
    auto previous = summary_of({1.0e5, 2.0e6}, 6.5e9, kNow - std::chrono::minutes(1));
    previous.white_level_dn = 15000;
    auto s = make_strategy("predictive", caps, {}, previous, kNow);
    const auto taken = run(*s, scene, caps);
    previous.white_level_dn = 16380;
    auto reference = make_strategy("predictive", caps, {}, previous, kNow);
    const auto planned_for_it = run(*reference, scene, caps);
    ASSERT_EQ(planned_for_it.size(), 5u);
    ASSERT_EQ(taken.size(), planned_for_it.size());
    EXPECT_NEAR(stops_between(taken[0], taken[1]), 3.0, 1e-9);
    // After the longer frame, the new plan's sun block as planned.
    for (std::size_t i = 2; i < taken.size(); ++i) EXPECT_EQ(taken[i].settings, planned_for_it[i].settings) << i;
    EXPECT_GE(scene.low * exposure_factor(taken[1].settings), 9000.0 / 8.0);
    EXPECT_FALSE(judge({1.0e5, 2.0e6}, taken[0].settings, {}).saturated);
    EXPECT_FALSE(judge(scene, shortest_of(taken).settings, {}).saturated);
    // No frame repeats another within the strategies' 0.3 stops (kMinUsefulExtensionStops).
    for (std::size_t i = 0; i < taken.size(); ++i) {
        for (std::size_t j = i + 1; j < taken.size(); ++j) {
            EXPECT_GE(std::abs(stops_between(taken[i], taken[j])), 0.3) << i << " " << j;
        }
    }
    EXPECT_TRUE(s->flags().empty());
}

TEST(PredictiveStrategy, FourteenBitCameraWithThresholdsConfiguredForTwelveBits) {
    const auto caps = standard_camera();
    StrategyLimits limits;
    limits.thresholds.underexposed_dn = 125;
    limits.thresholds.saturated_dn = 2250;
    limits.thresholds.reference_white_level_dn = 4095;
    const ExposureThresholds scaled = limits.thresholds.scaled_to(16383);
    EXPECT_EQ(scaled.underexposed_dn, 500);
    EXPECT_EQ(scaled.saturated_dn, 9002);
    auto previous = summary_of({4.0e5, 2.0e6}, 1.5e10, kNow - std::chrono::minutes(1));
    previous.white_level_dn = 16383;
    auto s = predictive(previous, limits);
    const Scene scene{4.0e5, 1.5e10};
    const auto taken = run(*s, scene, caps, scaled, 16383);
    ASSERT_EQ(taken.size(), 5u);  // as for the reference camera: the same sky in 14-bit DN
    EXPECT_FALSE(judge(scene, shortest_of(taken).settings, scaled).saturated);
    EXPECT_FALSE(judge(scene, longest_of(taken).settings, scaled).underexposed);
    EXPECT_FALSE(has_flag(*s, "plan_extended"));

    // A summary that does not say is planned at the configured 4095: its first frame, f/16 1/4 s,
    // is 2 stops under the 14-bit plan's bright-end frame (f/4 1/15 s), which is taken next. The
    // first frame already holds the sky's bright end, so the sun block spreads from it: 11 stops to
    // the sun's limit in 3 even gaps, not the 14-bit plan's 4 from f/4 1/15 s. Five frames, as many
    // as planned for 14 bits from the start.
    previous.white_level_dn = 0;
    auto unknown = predictive(previous, limits);
    const auto replanned = run(*unknown, scene, caps, scaled, 16383);
    expect_sequence(replanned, {{16, 1.0 / 4, "plan"},
                                {4, 1.0 / 15, "plan"},
                                {16, 1.0 / 50, "plan"},
                                {16, 1.0 / 640, "plan"},
                                {16, 1.0 / 8000, "plan"}});
    EXPECT_EQ(replanned[1].settings, taken.front().settings);
    const double sun_block_max_gap_stops = std::log2(9002.0 / 500.0) - 0.5;
    for (std::size_t i = 3; i < replanned.size(); ++i) {
        EXPECT_LE(-stops_between(replanned[i - 1], replanned[i]), sun_block_max_gap_stops + 1.0 / 6) << i;
    }
    EXPECT_LE(-stops_between(replanned[0], replanned[2]), sun_block_max_gap_stops + 1.0 / 6);
    EXPECT_FALSE(judge(scene, shortest_of(replanned).settings, scaled).saturated);
    EXPECT_GE(scene.low * exposure_factor(longest_of(replanned).settings), 9002.0 / 8.0);
    EXPECT_TRUE(unknown->flags().empty());
}

// --- thresholds, mask, analysis ------------------------------------------------------------------

TEST(ExposureThresholds, ScaleWithTheWhiteLevel) {
    const ExposureThresholds t;
    const auto s = t.scaled_to(4095);
    EXPECT_EQ(s.underexposed_dn, 125);
    EXPECT_EQ(s.saturated_dn, 2250);
    EXPECT_EQ(s.reference_white_level_dn, 4095);
    EXPECT_EQ(s.tolerance_pixels, t.tolerance_pixels);
    const auto same = t.scaled_to(16380);
    EXPECT_EQ(same.underexposed_dn, 500);
    EXPECT_EQ(same.saturated_dn, 9000);
    EXPECT_EQ(t.scaled_to(65535).saturated_dn, 36008);  // 9000 · 65535/16380 = 36008.2
    EXPECT_THROW(t.scaled_to(0), std::invalid_argument);
}

TEST(ExposureThresholds, ToleranceScalesWithFrameAreaWithAFloor) {
    ExposureThresholds t;  // 16 pixels at 21 MP, never fewer than 4
    EXPECT_EQ(t.tolerance_for(5616ULL * 3744ULL), 16u);
    EXPECT_EQ(t.tolerance_for(4ULL * 5616ULL * 3744ULL), 64u);
    EXPECT_EQ(t.tolerance_for(5616ULL * 3744ULL / 2), 8u);
    EXPECT_EQ(t.tolerance_for(5616ULL * 3744ULL / 2 + 1), 9u);  // rounded up
    EXPECT_EQ(t.tolerance_for(600 * 400), 4u);                  // the floor, not 0.18
    EXPECT_EQ(t.tolerance_for(0), 0u);
    EXPECT_EQ(t.scaled_to(4095).tolerance_for(600 * 400), 4u);  // a pixel count: the white level leaves it
    t.tolerance_reference_frame_px = 0;                         // unscaled
    EXPECT_EQ(t.tolerance_for(600 * 400), 16u);
    t = {};
    t.tolerance_pixels = 2;  // the floor never exceeds the tolerance itself
    EXPECT_EQ(t.tolerance_for(600 * 400), 2u);
    t.tolerance_pixels = 0;  // no tolerance at all
    EXPECT_EQ(t.tolerance_for(5616ULL * 3744ULL), 0u);
}

Calibration test_calibration(int w, int h) {
    Calibration c;
    c.id = "test";
    c.width_px = w;
    c.height_px = h;
    c.fisheye = {w / 2.0 + 1.3, h / 2.0 - 0.7, h * 0.45, 0.0};
    return c;
}

void expect_mask_matches_is_sky(const Calibration& c, int w, int h) {
    const SkyMask mask(c, w, h);
    const double sx = static_cast<double>(c.width_px) / w, sy = static_cast<double>(c.height_px) / h;
    std::uint64_t count = 0;
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const auto d = c.direction_of_pixel((x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5);
            const bool sky = d && c.is_sky(*d);
            ASSERT_EQ(mask.contains(x, y), sky) << x << "," << y;
            count += sky;
        }
    }
    EXPECT_EQ(mask.pixel_count(), count);
    EXPECT_GT(count, 0u);
}

TEST(SkyMask, SpansAreExactlyTheSkyPixels) { expect_mask_matches_is_sky(test_calibration(160, 120), 160, 120); }

TEST(SkyMask, HorizonObstructionSplitsRows) {
    auto c = test_calibration(160, 120);
    c.horizon_min_elevation_deg.assign(360, 2.0);
    // A building to the north (image top): rows through it break into a left and a right run.
    for (int az = -15; az <= 15; ++az) c.horizon_min_elevation_deg[static_cast<std::size_t>((az + 360) % 360)] = 30.0;
    expect_mask_matches_is_sky(c, 160, 120);
    const SkyMask plain(test_calibration(160, 120), 160, 120);
    const SkyMask masked(c, 160, 120);
    EXPECT_LT(masked.pixel_count(), plain.pixel_count());
    EXPECT_GT(masked.spans().size(), plain.spans().size());  // the obstruction breaks rows in two
}

TEST(SkyMask, CanBeBuiltForAnotherResolution) { expect_mask_matches_is_sky(test_calibration(160, 120), 80, 60); }

TEST(SkyMask, RejectsDegenerateInput) {
    EXPECT_THROW(SkyMask(test_calibration(16, 16), 0, 16), std::invalid_argument);
    Calibration c;
    EXPECT_THROW(SkyMask(c, 16, 16), std::invalid_argument);
}

RawFrame random_frame(int w, int h, int black, std::uint32_t seed) {
    RawFrame f;
    f.width_px = w;
    f.height_px = h;
    f.black_level_dn = black;
    f.cfa_dn.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> dn(0, 16380);
    for (auto& v : f.cfa_dn) v = static_cast<std::uint16_t>(dn(rng));
    return f;
}

TEST(AnalyzeFrame, FastPathAgreesWithTheReference) {
    // Wide enough that middle rows hold a 2048-pixel block, 16-pixel blocks and a remainder.
    auto c = test_calibration(4800, 2200);
    c.fisheye.radius_px = 1300;  // the circle overflows the frame's height: middle spans of 2600 pixels
    const SkyMask mask(c, 4800, 2200);
    for (int black : {0, 256, 2047}) {
        const auto frame = random_frame(4800, 2200, black, static_cast<std::uint32_t>(black + 7));
        const auto ref = analyze_frame_reference(frame, mask, {});
        std::vector<AnalysisKernel> kernels{AnalysisKernel::automatic, AnalysisKernel::baseline};
        if (analysis_avx2_available()) kernels.push_back(AnalysisKernel::avx2);
        for (auto kernel : kernels) {
            SCOPED_TRACE("kernel " + std::to_string(static_cast<int>(kernel)));
            const auto fast = analyze_frame(frame, mask, {}, kernel);
            EXPECT_EQ(fast.sky_pixels, ref.sky_pixels);
            EXPECT_EQ(fast.saturated_pixels, ref.saturated_pixels);
            EXPECT_EQ(fast.underexposed_pixels, ref.underexposed_pixels);
            EXPECT_EQ(fast.max_dn, ref.max_dn);
            EXPECT_DOUBLE_EQ(fast.saturated_sky_fraction, ref.saturated_sky_fraction);
            EXPECT_EQ(fast.sky_end_samples, ref.sky_end_samples);
            EXPECT_DOUBLE_EQ(fast.sky_dark_end_dn, ref.sky_dark_end_dn);
            EXPECT_DOUBLE_EQ(fast.sky_bright_end_dn, ref.sky_bright_end_dn);
        }
        EXPECT_GT(ref.saturated_pixels, 0u);
        EXPECT_GT(ref.underexposed_pixels, 0u);
    }
}

TEST(AnalyzeFrame, OnlySkyPixelsCountAndThresholdsAreAboveBlack) {
    const auto c = test_calibration(64, 48);
    const SkyMask mask(c, 64, 48);
    RawFrame f;
    f.width_px = 64;
    f.height_px = 48;
    f.black_level_dn = 100;
    f.cfa_dn.assign(64 * 48, 16380);  // everything outside the circle is saturated
    for (const auto& s : mask.spans()) {
        for (int x = s.x_begin; x < s.x_end; ++x) f.cfa_dn[static_cast<std::size_t>(s.y * 64 + x)] = 100 + 600;
    }
    auto a = analyze_frame(f, mask, {});
    EXPECT_EQ(a.sky_pixels, mask.pixel_count());
    EXPECT_EQ(a.saturated_pixels, 0u);
    EXPECT_EQ(a.underexposed_pixels, 0u);
    EXPECT_EQ(a.max_dn, 600);
    EXPECT_FALSE(a.saturated);
    EXPECT_FALSE(a.underexposed);
    // 599 above black is underexposed with a threshold of 600; 8999 is not saturated, 9000 is.
    ExposureThresholds t;
    t.underexposed_dn = 601;
    t.tolerance_pixels = 0;
    a = analyze_frame(f, mask, t);
    EXPECT_EQ(a.underexposed_pixels, mask.pixel_count());
    EXPECT_DOUBLE_EQ(a.underexposed_sky_fraction, 1.0);
    const auto& s0 = mask.spans()[mask.spans().size() / 2];
    f.cfa_dn[static_cast<std::size_t>(s0.y * 64 + s0.x_begin)] = 100 + 8999;
    EXPECT_EQ(analyze_frame(f, mask, {}).saturated_pixels, 0u);
    f.cfa_dn[static_cast<std::size_t>(s0.y * 64 + s0.x_begin)] = 100 + 9000;
    EXPECT_EQ(analyze_frame(f, mask, {}).saturated_pixels, 1u);
}

TEST(AnalyzeFrame, AHandfulOfHotPixelsDoesNotCountAsSaturation) {
    const auto c = test_calibration(64, 48);
    const SkyMask mask(c, 64, 48);
    RawFrame f;
    f.width_px = 64;
    f.height_px = 48;
    f.cfa_dn.assign(64 * 48, 2000);
    ExposureThresholds t;
    t.tolerance_pixels = 5;
    t.tolerance_reference_frame_px = 0;  // the count as is
    int placed = 0;
    // Every third row: lone defects, no two of them neighbours.
    for (std::size_t i = 0; i < mask.spans().size() && placed < 5; i += 3) {
        const auto& s = mask.spans()[i];
        f.cfa_dn[static_cast<std::size_t>(s.y * 64 + s.x_begin)] = 16380;  // hot
        ++placed;
    }
    auto a = analyze_frame(f, mask, t);
    EXPECT_EQ(a.saturated_pixels, 5u);
    EXPECT_EQ(a.tolerance_px, 5u);
    EXPECT_FALSE(a.saturated);
    EXPECT_FALSE(a.saturated_cluster);
    const auto& s = mask.spans()[mask.spans().size() / 2 + 1];
    f.cfa_dn[static_cast<std::size_t>(s.y * 64 + s.x_begin + 3)] = 16380;
    a = analyze_frame(f, mask, t);
    EXPECT_EQ(a.saturated_pixels, 6u);
    EXPECT_TRUE(a.saturated);
    // Dead pixels likewise.
    for (auto& v : f.cfa_dn) v = v == 16380 ? 0 : 2000;
    a = analyze_frame(f, mask, t);
    EXPECT_EQ(a.underexposed_pixels, 6u);
    EXPECT_TRUE(a.underexposed);
    EXPECT_FALSE(a.saturated);
}

// Sky pixels of test_calibration(64, 48) (centre 33.3, 23.3; radius 21.6), far from each other.
constexpr int kLone[][2] = {{25, 16}, {41, 16}, {25, 30}, {41, 30}};

RawFrame uniform_frame(int w, int h, std::uint16_t dn) {
    RawFrame f;
    f.width_px = w;
    f.height_px = h;
    f.cfa_dn.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), dn);
    return f;
}

void set_dn(RawFrame& f, int x, int y, std::uint16_t dn) {
    f.cfa_dn[static_cast<std::size_t>(y) * static_cast<std::size_t>(f.width_px) + static_cast<std::size_t>(x)] = dn;
}

ExposureThresholds tolerating(std::uint32_t pixels) {
    ExposureThresholds t;
    t.tolerance_pixels = pixels;
    t.tolerance_reference_frame_px = 0;
    return t;
}

TEST(AnalyzeFrame, SkyEndsAreQuantilesOfTheSkyWithoutTheSunsRegion) {
    const SkyMask mask(test_calibration(64, 48), 64, 48);
    RawFrame f = uniform_frame(64, 48, 0);
    f.black_level_dn = 100;
    // Sky from 100 to 2000 DN above black along x; a bright disc of 16000 DN where the sun is.
    for (const auto& s : mask.spans()) {
        for (int x = s.x_begin; x < s.x_end; ++x) set_dn(f, x, s.y, static_cast<std::uint16_t>(100 + 100 + x * 30));
    }
    const SunRegion sun{32.0, 24.0, 3.0};
    for (int y = 20; y < 28; ++y)
        for (int x = 28; x < 36; ++x)
            if (sun.contains(x, y)) set_dn(f, x, y, 16100);
    const auto with_sun = analyze_frame(f, mask, {}, sun);
    const auto blind = analyze_frame(f, mask, {});
    ASSERT_GT(with_sun.sky_end_samples, 0u);
    EXPECT_LT(with_sun.sky_end_samples, blind.sky_end_samples) << "the sun's region leaves the sample";
    EXPECT_NEAR(blind.sky_end_samples, mask.pixel_count() / 6.0, static_cast<double>(mask.spans().size()));
    // The disc is more than 0.1% of the sampled sky: only the sun's region keeps it out of the bright end.
    EXPECT_NEAR(blind.sky_bright_end_dn, 16000.0, 4.0);
    std::uint16_t brightest_sky = 0, dimmest_sky = 65535;
    for (const auto& s : mask.spans()) {
        for (int x = s.x_begin; x < s.x_end; ++x) {
            if (sun.contains(x, s.y)) continue;
            brightest_sky = std::max(brightest_sky, f.at(x, s.y));
            dimmest_sky = std::min(dimmest_sky, f.at(x, s.y));
        }
    }
    EXPECT_LE(with_sun.sky_bright_end_dn, brightest_sky - 100 + 4.0);
    EXPECT_GT(with_sun.sky_bright_end_dn, brightest_sky - 100 - 40.0);
    EXPECT_GE(with_sun.sky_dark_end_dn, dimmest_sky - 100 - 4.0);
    EXPECT_LT(with_sun.sky_dark_end_dn, dimmest_sky - 100 + 40.0);
    const auto reference = analyze_frame_reference(f, mask, {}, sun);
    EXPECT_EQ(reference.sky_end_samples, with_sun.sky_end_samples);
    EXPECT_DOUBLE_EQ(reference.sky_bright_end_dn, with_sun.sky_bright_end_dn);
    EXPECT_DOUBLE_EQ(reference.sky_dark_end_dn, with_sun.sky_dark_end_dn);
}

void expect_same_verdict(const FrameAnalysis& a, const FrameAnalysis& b) {
    EXPECT_EQ(a.saturated, b.saturated);
    EXPECT_EQ(a.saturated_at_sun, b.saturated_at_sun);
    EXPECT_EQ(a.saturated_cluster, b.saturated_cluster);
    EXPECT_EQ(a.saturated_pixels, b.saturated_pixels);
    EXPECT_EQ(a.tolerance_px, b.tolerance_px);
}

TEST(AnalyzeFrame, LoneDefectsAreToleratedButTouchingSaturatedPixelsAreNot) {
    const SkyMask mask(test_calibration(64, 48), 64, 48);
    RawFrame f = uniform_frame(64, 48, 2000);
    for (const auto& p : kLone) {
        ASSERT_TRUE(mask.contains(p[0], p[1]));
        set_dn(f, p[0], p[1], 16380);
    }
    const auto t = tolerating(6);
    auto a = analyze_frame(f, mask, t);
    EXPECT_EQ(a.saturated_pixels, 4u);
    EXPECT_FALSE(a.saturated);
    EXPECT_FALSE(a.saturated_cluster);
    expect_same_verdict(a, analyze_frame_reference(f, mask, t));
    // A diagonal neighbour of one of them: two saturated pixels touching are a bright spot
    // (a sun of two pixels, a cloud edge), not two defects, although 5 <= 6.
    set_dn(f, kLone[2][0] + 1, kLone[2][1] + 1, 16380);
    a = analyze_frame(f, mask, t);
    EXPECT_EQ(a.saturated_pixels, 5u);
    EXPECT_TRUE(a.saturated);
    EXPECT_TRUE(a.saturated_cluster);
    EXPECT_FALSE(a.saturated_at_sun);
    expect_same_verdict(a, analyze_frame_reference(f, mask, t));
    std::vector<AnalysisKernel> kernels{AnalysisKernel::baseline};
    if (analysis_avx2_available()) kernels.push_back(AnalysisKernel::avx2);
    for (auto k : kernels) expect_same_verdict(a, analyze_frame(f, mask, t, std::nullopt, k));
}

TEST(AnalyzeFrame, ASaturatedPixelAtTheSunIsNeverTolerated) {
    const SkyMask mask(test_calibration(64, 48), 64, 48);
    RawFrame f = uniform_frame(64, 48, 2000);
    set_dn(f, 30, 20, 16380);  // a one-pixel sun, or a stuck pixel: only the ephemeris can tell
    const auto t = tolerating(6);
    EXPECT_FALSE(analyze_frame(f, mask, t).saturated);
    const SunRegion at_the_sun{31.2, 20.9, 2.0};
    auto a = analyze_frame(f, mask, t, at_the_sun);
    EXPECT_TRUE(a.saturated);
    EXPECT_TRUE(a.saturated_at_sun);
    EXPECT_FALSE(a.saturated_cluster);
    expect_same_verdict(a, analyze_frame_reference(f, mask, t, at_the_sun));
    const SunRegion elsewhere{45.0, 30.0, 2.0};
    a = analyze_frame(f, mask, t, elsewhere);
    EXPECT_FALSE(a.saturated);
    expect_same_verdict(a, analyze_frame_reference(f, mask, t, elsewhere));
    // Beyond the tolerance the frame is saturated wherever the pixels are.
    for (const auto& p : kLone) set_dn(f, p[0], p[1], 16380);
    EXPECT_TRUE(analyze_frame(f, mask, tolerating(4), elsewhere).saturated);
}

TEST(SunRegion, FollowsTheEphemerisThroughTheCalibrationAtAnySize) {
    Calibration c = test_calibration(1600, 1200);
    c.fisheye.radius_px = 560.0;
    const Site la{34.02, -118.29, 70.0};
    const UtcTime noon = parse_iso8601("2026-06-21T19:50:00Z");
    const auto full = sun_region(c, la, noon, 1600, 1200);
    ASSERT_TRUE(full.has_value());
    const auto expected = c.pixel_of_direction(sun_position(la, noon).direction());
    ASSERT_TRUE(expected.has_value());
    EXPECT_NEAR(full->x_px, (*expected)[0], 1e-9);
    EXPECT_NEAR(full->y_px, (*expected)[1], 1e-9);
    EXPECT_NEAR(full->radius_px, 560.0 * (0.265 + kSunRegionMarginDeg) / 90.0, 1e-9);
    const auto half = sun_region(c, la, noon, 800, 600);  // a mask or frame at half size
    ASSERT_TRUE(half.has_value());
    EXPECT_NEAR(half->x_px, full->x_px / 2, 1e-9);
    EXPECT_NEAR(half->y_px, full->y_px / 2, 1e-9);
    // Never under two pixels, however small the frame.
    EXPECT_DOUBLE_EQ(sun_region(c, la, noon, 160, 120)->radius_px, 2.0);
    EXPECT_FALSE(sun_region(c, la, parse_iso8601("2026-06-21T10:00:00Z"), 1600, 1200).has_value());  // 3 a.m.
    EXPECT_THROW(sun_region(Calibration{}, la, noon, 16, 16), std::invalid_argument);
}

TEST(AnalyzeFrame, ScaledThresholdsJudgeATwelveBitCamera) {
    const auto c = test_calibration(64, 48);
    const SkyMask mask(c, 64, 48);
    RawFrame f;
    f.width_px = 64;
    f.height_px = 48;
    f.white_level_dn = 4095;
    f.cfa_dn.assign(64 * 48, 2300);  // above 2250 (9000 scaled to 12 bits), below 9000
    EXPECT_FALSE(analyze_frame(f, mask, {}).saturated);
    EXPECT_TRUE(analyze_frame(f, mask, ExposureThresholds{}.scaled_to(f.white_level_dn)).saturated);
    // A 14-bit camera judged by thresholds configured for a 12-bit one: 2250 DN becomes 9002.
    ExposureThresholds twelve_bit;
    twelve_bit.underexposed_dn = 125;
    twelve_bit.saturated_dn = 2250;
    twelve_bit.reference_white_level_dn = 4095;
    f.white_level_dn = 16383;
    f.cfa_dn.assign(64 * 48, 9000);
    EXPECT_TRUE(analyze_frame(f, mask, twelve_bit).saturated);
    EXPECT_FALSE(analyze_frame(f, mask, twelve_bit.scaled_to(f.white_level_dn)).saturated);
    f.cfa_dn.assign(64 * 48, 9002);
    EXPECT_TRUE(analyze_frame(f, mask, twelve_bit.scaled_to(f.white_level_dn)).saturated);
}

TEST(AnalyzeFrame, RejectsAMaskOfAnotherSize) {
    const SkyMask mask(test_calibration(64, 48), 64, 48);
    RawFrame f;
    f.width_px = 32;
    f.height_px = 24;
    f.cfa_dn.assign(32 * 24, 0);
    EXPECT_THROW(analyze_frame(f, mask, {}), std::invalid_argument);
}

TEST(CentreWeightedMean, WeightsTheCentreMore) {
    RawFrame f;
    f.width_px = 64;
    f.height_px = 64;
    f.black_level_dn = 10;
    f.cfa_dn.assign(64 * 64, 10 + 100);
    EXPECT_NEAR(centre_weighted_mean_dn(f), 100.0, 1e-9);
    for (int y = 24; y < 40; ++y)
        for (int x = 24; x < 40; ++x) f.cfa_dn[static_cast<std::size_t>(y * 64 + x)] = 10 + 1100;
    // The centre patch is 1/16 of the area but carries more than 1/16 of the weight.
    EXPECT_GT(centre_weighted_mean_dn(f), 100.0 + 1000.0 / 16.0 * 1.5);
}

// --- simulated sky at a small frame size -----------------------------------------------------------
// At 600x400 the solar disc (0.53°) is about one pixel: a tolerance of a few pixels for defects would
// let a saturated sun pass as one, and `paper` would stop after three frames with the sun clipped.

struct SimulatedRun {
    std::vector<RawFrame> raw;
    std::vector<ExposureSettings> frames;
    std::vector<FrameAnalysis> analyses;
    std::vector<std::string> flags;
};

struct SimulatedSky {
    WeatherPreset weather = WeatherPreset::clear;
    const char* time = "2026-06-21T19:50:00Z";  // local noon in Los Angeles: sun at 79°
    std::optional<double> sun_luminance_cd_m2;
    // Defects painted into every frame after capture: stuck at white, and dead at black.
    std::vector<std::array<int, 2>> stuck_px;
    std::vector<std::array<int, 2>> dead_px;
    bool sun_aware = true;  // pass the ephemeris sun region to the analysis
    int max_frames = StrategyLimits{}.max_frames;
    // A meter fooled by this many stops (positive: it exposes longer than the simulator's meter):
    // an Av request is taken at the meter's shutter shifted so, snapped to the camera's list.
    double meter_bias_stops = 0.0;
};

// The pipeline's loop (next, capture, analyse, observe) on the simulated camera.
SimulatedRun simulate(const std::string& strategy_name, const SimulatedSky& sky) {
    SceneConfig scene;
    scene.site = {34.02, -118.29, 70.0};
    scene.weather = sky.weather;
    scene.sun_luminance_cd_m2 = sky.sun_luminance_cd_m2;
    ManualClock clock(parse_iso8601(sky.time));
    SimulatedCamera camera(scene, SimRigConfig::with_size(600, 400), clock);
    const Calibration calibration = camera.true_calibration();
    StrategyLimits limits;
    limits.max_frames = sky.max_frames;
    auto strategy = make_strategy(strategy_name, camera.capabilities(), limits, std::nullopt, clock.now());
    const SkyMask mask(calibration, 600, 400);
    SimulatedRun run;
    while (auto planned = strategy->next()) {
        CaptureRequest request = planned->request;
        if (!request.shutter_s && sky.meter_bias_stops != 0.0) {
            const double metered_s = camera.meter_shutter_s(request.f_number, request.iso, clock.now());
            const double biased_s = metered_s * std::exp2(sky.meter_bias_stops);
            request.shutter_s =
                snap_shutter(camera.capabilities(), std::min(biased_s, request.av_longest_shutter_s.value_or(biased_s)))
                    .value;
        }
        RawFrame frame = camera.capture(request);
        run.raw.push_back(frame);
        for (const auto& p : sky.stuck_px) set_dn(frame, p[0], p[1], static_cast<std::uint16_t>(frame.white_level_dn));
        for (const auto& p : sky.dead_px) set_dn(frame, p[0], p[1], 0);
        const UtcTime mid = frame.exposure_start + (frame.exposure_end - frame.exposure_start) / 2;
        const auto sun = sky.sun_aware ? sun_region(calibration, scene.site, mid, 600, 400) : std::nullopt;
        const auto analysis = analyze_frame(frame, mask, limits.thresholds.scaled_to(frame.white_level_dn), sun);
        strategy->observe(frame, analysis);
        run.frames.push_back(frame.settings);
        run.analyses.push_back(analysis);
        if (run.frames.size() > 40) {
            ADD_FAILURE() << strategy_name << " does not terminate";
            break;
        }
    }
    run.flags = strategy->flags();
    return run;
}

bool has(const std::vector<std::string>& flags, const std::string& flag) {
    return std::find(flags.begin(), flags.end(), flag) != flags.end();
}

std::size_t shortest(const SimulatedRun& r) {
    std::size_t best = 0;
    for (std::size_t i = 1; i < r.frames.size(); ++i) {
        if (exposure_factor(r.frames[i]) < exposure_factor(r.frames[best])) best = i;
    }
    return best;
}

TEST(SimulatedSmallFrame, PaperDrivesASaturatedOnePixelSunDownToF16At8000) {
    const SimulatedRun r = simulate("paper", {});
    ASSERT_FALSE(r.frames.empty());
    const std::size_t s = shortest(r);
    EXPECT_DOUBLE_EQ(r.frames[s].f_number, 16.0);
    EXPECT_DOUBLE_EQ(r.frames[s].shutter_s, 1.0 / 8000);
    EXPECT_EQ(r.analyses[s].saturated_pixels, 0u);  // the sun's core holds in the shortest frame
    EXPECT_FALSE(has(r.flags, "sun_clipped"));
    EXPECT_GT(r.frames.size(), 3u);
    // Every f/16 frame but the last saw the sun saturated, however few its pixels.
    for (std::size_t i = 0; i + 1 < r.frames.size(); ++i) {
        if (r.frames[i].f_number == 16.0) {
            EXPECT_TRUE(r.analyses[i].saturated) << i;
        }
    }
}

TEST(SimulatedSmallFrame, AHandfulOfDefectsForcesNoFrames) {
    // Stuck and dead pixels well away from the sun (which is near the image centre at noon).
    SimulatedSky defective;
    defective.stuck_px = {{200, 120}, {420, 300}, {380, 110}};
    defective.dead_px = {{220, 280}, {410, 200}, {180, 200}};
    for (const auto weather : {WeatherPreset::clear, WeatherPreset::overcast}) {
        SCOPED_TRACE(to_string(weather));
        SimulatedSky clean;
        clean.weather = defective.weather = weather;
        const SimulatedRun a = simulate("paper", clean);
        const SimulatedRun b = simulate("paper", defective);
        ASSERT_EQ(b.frames.size(), a.frames.size());
        for (std::size_t i = 0; i < a.frames.size(); ++i) EXPECT_EQ(b.frames[i], a.frames[i]) << i;
        EXPECT_EQ(b.flags, a.flags);
        EXPECT_GT(b.analyses.back().saturated_pixels + b.analyses.back().underexposed_pixels, 0u);
    }
}

TEST(SimulatedSmallFrame, SunClippedOnlyWhenEvenTheShortestFrameSaturates) {
    SimulatedSky too_bright;  // a sun 30 times brighter than any the ND filter was chosen for
    too_bright.sun_luminance_cd_m2 = 5.0e10;
    // Its glare makes the meter pick 1/160 s, so the dark loop takes three frames first and the
    // default seven run out before 1/8000 s: clipped, and said so.
    const SimulatedRun cut = simulate("paper", too_bright);
    EXPECT_EQ(cut.frames.size(), 7u);
    EXPECT_TRUE(has(cut.flags, "frame_limit_reached"));
    EXPECT_TRUE(has(cut.flags, "sun_clipped"));
    too_bright.max_frames = 10;
    const SimulatedRun r = simulate("paper", too_bright);
    const std::size_t s = shortest(r);
    EXPECT_DOUBLE_EQ(r.frames[s].f_number, 16.0);
    EXPECT_DOUBLE_EQ(r.frames[s].shutter_s, 1.0 / 8000);
    EXPECT_TRUE(r.analyses[s].saturated);
    EXPECT_TRUE(r.analyses[s].saturated_at_sun || r.analyses[s].saturated_pixels > r.analyses[s].tolerance_px);
    EXPECT_TRUE(has(r.flags, "sun_clipped"));
    EXPECT_FALSE(has(r.flags, "frame_limit_reached"));
    // The same scene at the ordinary sun is not clipped (PaperDrivesASaturatedOnePixelSunDownToF16At8000).
}

TEST(SimulatedSmallFrame, WithoutTheSunRegionTheClusterRuleStillCarriesPaperToTheCore) {
    // A caller that does not know the site: the sun's saturated pixels touch one another in every
    // f/16 frame until the one that holds it, so touching pixels are never tolerated either. (A
    // sun saturating one lone pixel would pass as a defect: see ASaturatedPixelAtTheSunIsNeverTolerated.)
    SimulatedSky blind;
    blind.sun_aware = false;
    const SimulatedRun r = simulate("paper", blind);
    const std::size_t s = shortest(r);
    EXPECT_DOUBLE_EQ(r.frames[s].shutter_s, 1.0 / 8000);
    EXPECT_EQ(r.analyses[s].saturated_pixels, 0u);
    EXPECT_FALSE(has(r.flags, "sun_clipped"));
    bool cluster_decided = false;
    for (const auto& a : r.analyses) cluster_decided |= a.saturated_cluster;
    EXPECT_TRUE(cluster_decided);
}

TEST(SimulatedSmallFrame, Bracket1ReachesTheSunsCore) {
    const SimulatedRun r = simulate("bracket1", {});
    const std::size_t s = shortest(r);
    EXPECT_DOUBLE_EQ(r.frames[s].shutter_s, 1.0 / 8000);
    EXPECT_EQ(r.analyses[s].saturated_pixels, 0u);
    EXPECT_FALSE(has(r.flags, "sun_clipped"));
    // The frames next to it do saturate the one-pixel sun: the sun region keeps them honest.
    bool some_saturated_at_sun = false;
    for (const auto& a : r.analyses) some_saturated_at_sun |= a.saturated_at_sun;
    EXPECT_TRUE(some_saturated_at_sun);
}

// Sky pixels (of the 600x400 simulated frame) with no frame in [underexposed_dn, saturated_dn).
std::uint64_t sky_pixels_without_a_sample(const SimulatedRun& r) {
    ManualClock clock(UtcTime{});
    const SkyMask mask(SimulatedCamera(SceneConfig{}, SimRigConfig::with_size(600, 400), clock).true_calibration(), 600,
                       400);
    const ExposureThresholds t;
    std::uint64_t none = 0;
    for (const auto& span : mask.spans()) {
        for (int x = span.x_begin; x < span.x_end; ++x) {
            const bool sampled = std::any_of(r.raw.begin(), r.raw.end(), [&](const RawFrame& f) {
                const int dn = f.at(x, span.y) - f.black_level_dn;
                return dn >= t.underexposed_dn && dn < t.saturated_dn;
            });
            none += sampled ? 0 : 1;
        }
    }
    return none;
}

// An overcast sky metered 5 stops dark: the metering frame's whole sky sits below its window and
// nothing saturates, so its bright end measures how far off it is. The next frame, at the measured
// ratio, holds the whole sky; x8 steps would take 1/20, 0.4 and 2 s.
TEST(SimulatedSmallFrame, AMeterFiveStopsDarkUnderOvercastIsCorrectedByTheMeasuredRatio) {
    SimulatedSky sky;
    sky.weather = WeatherPreset::overcast;
    sky.meter_bias_stops = -5.0;
    const SimulatedRun r = simulate("paper", sky);
    ASSERT_EQ(r.frames.size(), 2u);
    EXPECT_GT(r.analyses[0].underexposed_sky_fraction, 0.99);
    EXPECT_GT(r.analyses[0].sky_end_samples, 0u);
    EXPECT_LT(r.analyses[0].sky_bright_end_dn, 9000.0 / std::exp2(3.5));
    EXPECT_GT(r.frames[1].shutter_s / r.frames[0].shutter_s, 8.0 * 1.2) << "a measured ratio, not a x8 step";
    EXPECT_FALSE(r.analyses[1].underexposed);
    EXPECT_FALSE(r.analyses[1].saturated);
    EXPECT_TRUE(r.flags.empty());
    EXPECT_EQ(sky_pixels_without_a_sample(r), 0u);
}

// A clear noon with the meter off by 3 and 5 stops either way: the frame too dark for the sky
// holds the sun, so it is a rung of the x8 ladder (from it the ladder needs no more frames than
// from a metered one: 7 to cover 18 stops in 3-stop gaps), and one too bright is capped at 2 s by
// the camera's Av. Never more frames than with a working meter, the sun and the sky as covered.
TEST(SimulatedSmallFrame, AMeterOffByThreeOrFiveStopsStillCoversSunAndSkyInNoMoreFrames) {
    const SimulatedRun metered = simulate("paper", {});
    const std::uint64_t metered_holes = sky_pixels_without_a_sample(metered);
    for (const double bias : {-5.0, -3.0, 3.0, 5.0}) {
        SCOPED_TRACE("meter off by " + std::to_string(bias) + " stops");
        SimulatedSky sky;
        sky.meter_bias_stops = bias;
        const SimulatedRun r = simulate("paper", sky);
        EXPECT_LE(r.frames.size(), metered.frames.size());
        EXPECT_TRUE(r.flags.empty()) << ::testing::PrintToString(r.flags);
        EXPECT_FALSE(r.analyses[shortest(r)].saturated) << "the sun is held";
        EXPECT_LE(sky_pixels_without_a_sample(r), metered_holes + 4);
    }
}

// A metering frame within 3.5 stops of the window (the sun's glare in a working meter) is imageA as
// the paper has it: the far-off rule leaves `paper` by day as it was.
TEST(SimulatedSmallFrame, AWorkingMetersFrameIsNotReadAsFarOff) {
    const SimulatedRun r = simulate("paper", {});
    ASSERT_GE(r.frames.size(), 2u);
    EXPECT_GT(r.analyses[0].sky_bright_end_dn, 9000.0 / std::exp2(3.5));
    EXPECT_DOUBLE_EQ(exposure_factor(r.frames[1]), 8.0 * exposure_factor(r.frames[0]));
}

}  // namespace
}  // namespace skyprobe

// --- ISO and long exposures beyond max_exposure_s ----------------------------------------------

namespace skyprobe {
namespace {

TEST(GainedExposures, PaperRaisesIsoBeforeLengtheningAndStopsAtTheCap) {
    const auto caps = standard_camera();  // ISO 100, 200, 400, 800
    StrategyLimits limits;
    limits.max_iso = 800;
    limits.long_exposure_cap_s = 8.0;
    auto s = paper(caps, limits);
    // Nothing reaches 500 DN. After 1 s the ideal 8.5 s at ISO 100 fits max_exposure_s at ISO 400
    // (2.13 s, snapped to 2 s): the lowest ISO that reaches it. The next ×8 needs 8.5 s even at
    // ISO 800, so it lengthens to the 8 s cap; beyond that nothing is left.
    const auto taken = run(*s, {10.0, 1.0e5}, caps);
    ASSERT_EQ(taken.size(), 5u);
    EXPECT_EQ(taken[2].settings.iso, 100);
    EXPECT_DOUBLE_EQ(taken[2].settings.shutter_s, 1.0);
    EXPECT_EQ(taken[3].settings.iso, 400);
    EXPECT_DOUBLE_EQ(taken[3].settings.shutter_s, 2.0);
    EXPECT_EQ(taken[4].settings.iso, 800);
    EXPECT_DOUBLE_EQ(taken[4].settings.shutter_s, 8.0);
    EXPECT_TRUE(has_flag(*s, "shadows_underexposed"));
}

TEST(GainedExposures, WithoutAMaxIsoEveryFrameStaysAtTheBaseIso) {
    const auto caps = standard_camera();
    auto s = paper(caps);
    const auto taken = run(*s, {10.0, 1.0e5}, caps);
    for (const auto& t : taken) EXPECT_EQ(t.settings.iso, 100);
    EXPECT_DOUBLE_EQ(longest_of(taken).settings.shutter_s, 2.0);
}

TEST(GainedExposures, MaxIsoTakesTheHighestListedIsoAtOrBelowIt) {
    const auto caps = standard_camera();  // lists 800, not 1000
    StrategyLimits limits;
    limits.max_iso = 1000;
    auto s = paper(caps, limits);
    const auto taken = run(*s, {10.0, 1.0e5}, caps);
    int highest = 0;
    for (const auto& t : taken) {
        highest = std::max(highest, t.settings.iso);
        EXPECT_NE(std::find(caps.isos.begin(), caps.isos.end(), t.settings.iso), caps.isos.end());
        EXPECT_LE(t.settings.shutter_s, 2.0) << "no long exposure without long_exposure_cap_s";
    }
    EXPECT_EQ(highest, 800);
}

TEST(GainedExposures, PredictivePlansTheLowestIsoThatMeetsItsNoiseTarget) {
    const auto caps = standard_camera();
    // The noise target (9000/8 = 1125 DN) for a dim sky of 2500 needs factor 0.45: 7.2 s at ISO
    // 100, 3.6 s at ISO 200 (beyond the 2 s budget), 1.8 s at ISO 400 (within it).
    const Scene dusk{2500.0, 2.5e4};
    StrategyLimits limits;
    limits.max_iso = 800;
    auto s = predictive(summary_of(dusk, 2.5e4, kNow - std::chrono::minutes(1)), limits);
    const auto taken = run(*s, dusk, caps);
    const Taken& longest = longest_of(taken);
    EXPECT_EQ(longest.settings.iso, 400);
    EXPECT_LE(longest.settings.shutter_s, 2.0);
    EXPECT_GE(dusk.low * exposure_factor(longest.settings), 1125.0 * std::exp2(-1.0 / 6.0));
    for (const auto& t : taken) EXPECT_LE(t.settings.iso, 400);
    // At ISO 100 only, the longest frame is 2 s and misses the target.
    auto base = predictive(summary_of(dusk, 2.5e4, kNow - std::chrono::minutes(1)));
    const auto at_base = run(*base, dusk, caps);
    EXPECT_EQ(longest_of(at_base).settings.iso, 100);
    EXPECT_LT(dusk.low * exposure_factor(longest_of(at_base).settings), 1125.0);
}

}  // namespace
}  // namespace skyprobe
