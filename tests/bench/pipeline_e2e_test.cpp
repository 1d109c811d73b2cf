// End to end against the simulator's ground truth: capture_probe on SimulatedCamera (small frames
// for speed), compared pixel by pixel with the truth the simulator renders.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/bench/metrics.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/integrals.hpp"
#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe {
namespace {

constexpr int kWidth = 600;
constexpr int kHeight = 400;

struct SceneSpec {
    SceneSpec(const char* t, WeatherPreset w = WeatherPreset::clear, std::optional<double> sun = std::nullopt)
        : time(t), weather(w), sun_luminance_cd_m2(sun) {}
    const char* time;
    WeatherPreset weather;
    std::optional<double> sun_luminance_cd_m2;
    double latitude_deg = 34.02;  // Los Angeles, the paper's roof
    double longitude_deg = -118.29;
};

// How a capture is set up beyond the scene. The defaults are the realistic rig: a 600x400 frame
// of the whole sky, the sky moving in real time during the bracket.
struct CaptureSetup {
    std::string strategy = "paper";
    bool noise_free = true;
    std::optional<SkyRadianceSummary> previous;
    // Accuracy against the truth: the scene stands still at the spec's time (SceneConfig::frozen_at),
    // so every frame and the truth image see the same sky. On a roof the sun drifts ~0.5° (1 px of a
    // 600x400 frame, a third of its disc at full resolution) during a 2-minute bracket, which no
    // merge can undo; that is not what these tests measure.
    bool freeze_scene = false;
    // A crop of the full-size (5616x3744) fisheye, crop_px square, centred on the sun: the disc
    // spans ~11 px there instead of ~1 px of the 600x400 frame.
    std::optional<int> sun_crop_px;
    std::optional<double> max_exposure_s;
    TimingProfile timing = TimingProfile::paper();
};

struct ProbeRun {
    PipelineResult result;
    Calibration calibration;
    CfaPattern cfa;        // the sensor's
    TruthImage truth;      // at the capture's mid-point
    TruthImage sun_truth;  // at the probe's sun_reference_time: what its sun's region shows
};

SimRigConfig rig_for(const SceneConfig& scene, const SceneSpec& spec, const CaptureSetup& setup) {
    if (!setup.sun_crop_px) return SimRigConfig::with_size(kWidth, kHeight);
    ManualClock unused(parse_iso8601(spec.time));
    const Calibration full = SimulatedCamera(scene, SimRigConfig::with_size(5616, 3744), unused).true_calibration();
    const SunPosition sun = sun_position(scene.site, parse_iso8601(spec.time));
    const auto at = full.pixel_of_direction({sun.azimuth_deg, sun.apparent_elevation_deg});
    EXPECT_TRUE(at.has_value()) << "the sun is below the horizon at " << spec.time;
    const int n = *setup.sun_crop_px;
    SimRigConfig rig = SimRigConfig::with_size(n, n);
    FisheyeGeometry g = full.fisheye;
    g.center_x_px += n / 2.0 - (at ? (*at)[0] : g.center_x_px);
    g.center_y_px += n / 2.0 - (at ? (*at)[1] : g.center_y_px);
    rig.fisheye = g;
    return rig;
}

ProbeRun capture(const SceneSpec& spec, const CaptureSetup& setup) {
    SceneConfig scene;
    scene.site = {spec.latitude_deg, spec.longitude_deg, 100.0};
    scene.weather = spec.weather;
    scene.sun_luminance_cd_m2 = spec.sun_luminance_cd_m2;
    scene.seed = 7;
    if (setup.freeze_scene) scene.frozen_at = parse_iso8601(spec.time);
    SimRigConfig rig = rig_for(scene, spec, setup);
    rig.sensor.noise = !setup.noise_free;
    rig.timing = setup.timing;
    ManualClock clock(parse_iso8601(spec.time));
    SimulatedCamera camera(scene, rig, clock);
    PipelineOptions options;
    options.strategy = setup.strategy;
    options.site = scene.site;
    options.previous = setup.previous;
    if (setup.max_exposure_s) options.limits.max_exposure_s = *setup.max_exposure_s;
    // The solar disc covers about one pixel of a 600x400 frame: no tolerance, or it would hide it.
    options.limits.thresholds.tolerance_pixels = 0;
    ProbeRun run;
    run.calibration = camera.true_calibration();
    run.cfa = camera.rig().sensor.cfa;
    run.result = capture_probe(camera, run.calibration, options, clock);
    const auto& m = run.result.probe.metadata;
    run.truth = camera.render_truth(m.capture_start + (m.capture_end - m.capture_start) / 2);
    run.sun_truth = setup.freeze_scene ? run.truth : camera.render_truth(m.sun_reference_time);
    return run;
}

ProbeRun capture(const SceneSpec& spec, const std::string& strategy, bool noise_free = true,
                 const std::optional<SkyRadianceSummary>& previous = std::nullopt) {
    CaptureSetup setup;
    setup.strategy = strategy;
    setup.noise_free = noise_free;
    setup.previous = previous;
    return capture(spec, setup);
}

bool has_flag(const ProbeMetadata& m, const std::string& flag) {
    return std::find(m.flags.begin(), m.flags.end(), flag) != m.flags.end();
}

// What a perfect merge would give (bench::developed_truth, shared with the bench's sun scoring): the
// truth sampled on the CFA as the sensor samples it and developed by the same develop() as the
// probe, with the probe's metadata (its sun's disc resampled alike). What remains between the two is
// the merge's error alone.
Probe developed_truth(const ProbeRun& run) {
    return bench::developed_truth(run.truth.rgb, run.calibration, run.cfa, DemosaicMode::half_size,
                                  run.result.probe.metadata);
}

double sky_range_stops(const ProbeRun& run) {
    double lo = INFINITY, hi = 0.0;
    for (int y = 0; y < run.calibration.height_px; ++y) {
        for (int x = 0; x < run.calibration.width_px; ++x) {
            const auto d = run.calibration.direction_of_pixel(x, y);
            if (!d || !run.calibration.is_sky(*d)) continue;
            const double l = run.calibration.luminance_cd_m2(run.truth.at(x, y));
            if (l <= 0.0) continue;
            lo = std::min(lo, l);
            hi = std::max(hi, l);
        }
    }
    return std::log2(hi / lo);
}

// Pixels with a valid sample, compared with the developed truth: the luminance, and each of the
// camera's own channels (the probe pixel taken back through the calibration's matrices), relative
// to itself. The camera channels are what the merge estimates; the Rec.709 channels are exact
// linear combinations of them, in which a weak channel (blue of a low-sun horizon, a tenth of the
// luminance) carries its neighbours' error several times over.
struct Comparison {
    std::uint64_t sky = 0;  // inside the circle, above the horizon
    std::uint64_t valid = 0;
    std::uint64_t outside_tolerance = 0;
    double worst_relative = 0.0;
};

Comparison compare_with_truth(const ProbeRun& run, double tolerance) {
    Comparison c;
    const Probe& p = run.result.probe;
    const Probe want_probe = developed_truth(run);
    const Calibration& cal = run.calibration;
    const Matrix3 to_camera = invert(multiply(cal.camera_to_rgb_cd_m2, cal.nd_correction));
    auto rgb = [](const Probe& q, std::size_t idx) {
        return Rgb{q.rgb_cd_m2[3 * idx], q.rgb_cd_m2[3 * idx + 1], q.rgb_cd_m2[3 * idx + 2]};
    };
    for (int j = 0; j < p.height_px; ++j) {
        for (int i = 0; i < p.width_px; ++i) {
            const auto idx =
                static_cast<std::size_t>(j) * static_cast<std::size_t>(p.width_px) + static_cast<std::size_t>(i);
            if (p.validity[idx] == static_cast<std::uint8_t>(Validity::outside_image)) continue;
            ++c.sky;
            if (p.validity[idx] != static_cast<std::uint8_t>(Validity::valid)) continue;
            ++c.valid;
            const Rgb want = rgb(want_probe, idx);
            const Rgb got = rgb(p, idx);
            const double want_lum = cal.luminance_cd_m2(want);
            double worst = std::abs(cal.luminance_cd_m2(got) - want_lum) / want_lum;
            const Rgb got_camera = multiply(to_camera, got);
            const Rgb want_camera = multiply(to_camera, want);
            for (std::size_t ch = 0; ch < 3; ++ch) {
                worst = std::max(worst, std::abs(got_camera[ch] - want_camera[ch]) / std::abs(want_camera[ch]));
            }
            // And the output colour as a whole (Rec.709 RGB, the vector's length). Not each Rec.709
            // channel alone: near a low sun the blue channel is a small difference of large camera
            // channels, and the sensor's 4 DN step alone moves it by up to 0.16%.
            double diff2 = 0.0, want2 = 0.0;
            for (std::size_t ch = 0; ch < 3; ++ch) {
                diff2 += (got[ch] - want[ch]) * (got[ch] - want[ch]);
                want2 += want[ch] * want[ch];
            }
            worst = std::max(worst, std::sqrt(diff2 / want2));
            c.worst_relative = std::max(c.worst_relative, worst);
            if (!(worst <= tolerance)) ++c.outside_tolerance;
        }
    }
    return c;
}

// The sensor model itself, one long frame: with noise off each raw sample is the truth through the
// optics and the sensor, rounded to the 4 DN step, so it is within half a step of the expectation.
// (Before the dark current's mean was left to the black level, a 30 s frame carried 3.6 DN more.)
TEST(Simulator, NoiseFreeFrameIsTheTruthWithinHalfAQuantisationStep) {
    SceneConfig scene;
    scene.site = {34.02, -118.29, 100.0};
    SimRigConfig rig = SimRigConfig::with_size(kWidth, kHeight);
    rig.sensor.noise = false;
    ManualClock clock(parse_iso8601("2026-06-21T19:50:00Z"));
    SimulatedCamera camera(scene, rig, clock);
    const Calibration cal = camera.true_calibration();
    const ExposureSettings settings{16.0, 30.0, 100};
    const RawFrame frame = camera.render_frame(settings, clock.now(), clock.now() + seconds_to_duration(30.0));
    const TruthImage truth = camera.render_truth(SimulatedCamera::scene_time(frame));
    const Matrix3 to_camera = invert(multiply(cal.camera_to_rgb_cd_m2, cal.nd_correction));
    const double half_step_dn = rig.sensor.quantisation_step_dn / 2.0;
    std::uint64_t compared = 0, outside = 0;
    double sum_error_dn = 0.0;
    for (int y = 0; y < kHeight; ++y) {
        for (int x = 0; x < kWidth; ++x) {
            const auto d = cal.direction_of_pixel(x, y);
            if (!d || (x % 7 && y % 7)) continue;  // a sparse sample is plenty
            const double rho = std::hypot(x + 0.5 - cal.fisheye.center_x_px, y + 0.5 - cal.fisheye.center_y_px) /
                               cal.fisheye.radius_px;
            const double want_dn =
                multiply(to_camera, truth.at(x, y))[static_cast<std::size_t>(frame.cfa.color(x, y))] *
                exposure_factor(settings) * cal.vignetting_at(settings.f_number, rho);
            const int raw = frame.cfa_dn[static_cast<std::size_t>(y) * kWidth + static_cast<std::size_t>(x)];
            const double got_dn = raw - frame.black_level_dn;
            if (want_dn < 500.0 || raw > rig.sensor.linear_limit_dn - 100) continue;  // the linear range only
            ++compared;
            sum_error_dn += got_dn - want_dn;
            // Float evaluation inside the simulator: a little slack on top of the half step.
            if (std::abs(got_dn - want_dn) > half_step_dn + 1e-4 * want_dn) ++outside;
        }
    }
    ASSERT_GT(compared, 5000u);
    EXPECT_EQ(outside, 0u);
    EXPECT_LT(std::abs(sum_error_dn / static_cast<double>(compared)), 0.2) << "mean error, DN";
}

TEST(Simulator, AFrozenSceneIsTheSameSkyAtEveryTime) {
    SceneConfig scene;
    scene.site = {34.02, -118.29, 100.0};
    scene.weather = WeatherPreset::broken;  // clouds move with the wind too
    scene.frozen_at = parse_iso8601("2026-06-21T19:50:00Z");
    const SkyScene frozen(scene);
    const SkySnapshot a = frozen.at(parse_iso8601("2026-06-21T19:50:00Z"));
    const SkySnapshot b = frozen.at(parse_iso8601("2026-06-21T19:52:00Z"));
    EXPECT_EQ(a.sun().azimuth_deg, b.sun().azimuth_deg);
    for (const SkyDirection d : {SkyDirection{10.0, 30.0}, SkyDirection{200.0, 60.0}, SkyDirection{95.0, 5.0}}) {
        EXPECT_EQ(a.luminance_cd_m2(d), b.luminance_cd_m2(d));
    }
    scene.frozen_at.reset();
    const SkyScene moving(scene);
    EXPECT_NE(moving.at(parse_iso8601("2026-06-21T19:50:00Z")).sun().azimuth_deg,
              moving.at(parse_iso8601("2026-06-21T19:52:00Z")).sun().azimuth_deg);
}

TEST(EndToEnd, NoiseFreeProbeMatchesTruthOnEveryValidSkyPixel) {
    // The sun just above the horizon with its disc at high-sun brightness: the sky's dark side
    // against the sun spans more than 22 stops. bracket1 (1 stop apart) gives every pixel a sample
    // in [4500, 9000) DN, far enough above the sensor's 4 DN quantisation step for 0.1%; reaching
    // the dark sky 22 stops below the sun takes f/4 30 s, past the 2 s cap kept for moving clouds
    // (the scene here stands still and is clear).
    CaptureSetup setup;
    setup.strategy = "bracket1";
    setup.freeze_scene = true;
    setup.max_exposure_s = 30.0;
    const ProbeRun run = capture({"2026-06-21T12:53:00Z", WeatherPreset::clear, 2.4e9}, setup);
    const double stops = sky_range_stops(run);
    EXPECT_GE(stops, 22.0) << "the scene must span at least 22 stops";
    const Comparison c = compare_with_truth(run, 1e-3);
    EXPECT_GE(c.valid, c.sky * 99 / 100) << "nearly every sky pixel has a valid sample";
    EXPECT_EQ(c.outside_tolerance, 0u) << "worst relative error " << c.worst_relative << " over " << c.valid
                                       << " valid pixels, scene " << stops << " stops";
    EXPECT_FALSE(has_flag(run.result.probe.metadata, "sun_clipped"));
}

Probe truth_probe(const ProbeRun& run, const TruthImage& truth) {
    Probe p;
    p.width_px = truth.width_px;
    p.height_px = truth.height_px;
    p.rgb_cd_m2 = truth.rgb;
    p.fisheye = run.calibration.fisheye;
    p.luminance_weights = run.calibration.luminance_weights;
    p.validity.assign(static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px),
                      static_cast<std::uint8_t>(Validity::valid));
    return p;
}

SkyDirection apparent_sun(const ProbeMetadata& m) { return {m.sun.azimuth_deg, m.sun.apparent_elevation_deg}; }

// The probe's sun energy (disc + 5°) against `truth`'s, the scene at the capture's middle or at the
// probe's sun reference time: within 1% and not a lower bound.
void expect_sun_energy_within_one_percent(const ProbeRun& run, const TruthImage& truth) {
    const auto& m = run.result.probe.metadata;
    const auto got = sun_energy(run.result.probe, run.calibration, apparent_sun(m), 5.0);
    const auto want = sun_energy(truth_probe(run, truth), run.calibration, apparent_sun(m), 5.0);
    ASSERT_GT(want.luminance_lx, 0.0);
    EXPECT_FALSE(got.lower_bound);
    EXPECT_NEAR(got.luminance_lx / want.luminance_lx, 1.0, 0.01)
        << "probe " << got.luminance_lx << " lx, truth " << want.luminance_lx << " lx";
}

TEST(EndToEnd, SunEnergyWithinOnePercentWhenTheShortestFrameHoldsIt) {
    // At full resolution (a crop around the sun) the disc spans ~11 px; the probe and the truth are
    // integrated by the same sun_energy() over the same disc + 5° cone (~100 px, inside the crop).
    CaptureSetup setup;
    setup.strategy = "paper";
    setup.freeze_scene = true;
    setup.sun_crop_px = 256;
    const ProbeRun run = capture({"2026-06-21T19:50:00Z"}, setup);  // high summer sun over LA
    const auto& m = run.result.probe.metadata;
    ASSERT_GT(m.sun.elevation_deg, 60.0);
    ASSERT_FALSE(has_flag(m, "sun_clipped")) << "the shortest frame should hold the high sun";
    EXPECT_FALSE(has_flag(m, "sun_moment_mixed")) << "a clear sky's sun region is one moment";
    expect_sun_energy_within_one_percent(run, run.truth);
}

TEST(EndToEnd, SunEnergyWithinOnePercentWithTheSunMovingOnAModernBody) {
    // The real motion, on a current body (0.6 s transfer): the bracket lasts a few seconds and the
    // sun moves a fraction of a pixel. The truth is the scene at the probe's sun reference time.
    CaptureSetup setup;
    setup.strategy = "paper";
    setup.sun_crop_px = 256;
    setup.timing = TimingProfile::modern();
    const ProbeRun run = capture({"2026-06-21T19:50:00Z"}, setup);
    const auto& m = run.result.probe.metadata;
    ASSERT_FALSE(has_flag(m, "sun_clipped"));
    EXPECT_FALSE(has_flag(m, "sun_moment_mixed")) << "the 1% holds for an unflagged probe";
    expect_sun_energy_within_one_percent(run, run.sun_truth);
}

TEST(EndToEnd, SunEnergyWithTheSunMovingOnThePaperRigMatchesTheSunReferenceTime) {
    // The paper's 2004 timing: the bracket takes ~42 s and its shortest frame, the only one that holds
    // the disc, comes last; at full resolution (a crop around the sun, disc ~11 px) the disc moves a
    // third of its diameter in that time. Inside the merge's sun region that frame wins the motion
    // disagreements, so the probe's sun is the disc as it was then (sun_reference_time), whole.
    // Measured: probe/truth 1.0043 with the sun region; 0.7988 with the nearest-reference rule alone.
    CaptureSetup setup;
    setup.strategy = "paper";
    setup.sun_crop_px = 256;
    const ProbeRun run = capture({"2026-06-21T19:50:00Z"}, setup);
    const auto& m = run.result.probe.metadata;
    ASSERT_FALSE(has_flag(m, "sun_clipped"));
    EXPECT_FALSE(has_flag(m, "sun_moment_mixed")) << "the 1% holds for an unflagged probe";
    ASSERT_GE(m.frames.size(), 3u);
    // The disc's moment, the last frame's, not the sky's: a crop around the sun is mostly its bright
    // surround, which the metering frame saturates, so the sky here shows the later frames' moment.
    EXPECT_EQ(m.sun_reference_time, shortest_frame_middle(m.frames));
    EXPECT_EQ(m.sun_reference_time, frame_middle(m.frames.back()));
    EXPECT_GT(duration_to_seconds(m.sun_reference_time - frame_middle(m.frames.front())), 20.0);
    const SunPosition at_sun_time = sun_position(m.site, m.sun_reference_time);
    EXPECT_EQ(m.sun.azimuth_deg, at_sun_time.azimuth_deg);  // the header's sun is the disc in the image
    expect_sun_energy_within_one_percent(run, run.sun_truth);
}

TEST(EndToEnd, NoiseFreeProbesSunErrorDecomposesIntoSamplingAndMerge) {
    // At 600x400 the disc is about one pixel: against the scene's truth the probe's sun energy is off
    // by what sampling that pixel on the CFA costs (its colour read from its aureole), whatever the
    // merge does. Against the truth sampled and developed like the probe only the merge's error is left.
    CaptureSetup setup;
    setup.freeze_scene = true;
    const ProbeRun run = capture({"2026-06-21T19:50:00Z"}, setup);
    const Probe& p = run.result.probe;
    ASSERT_FALSE(has_flag(p.metadata, "sun_clipped"));
    const bench::LinearImage image{run.truth.width_px, run.truth.height_px, run.truth.rgb, run.calibration.fisheye};
    const auto scene =
        bench::luminance_on_grid(image, run.calibration.luminance_weights, p.fisheye, p.width_px, p.height_px);
    const auto sampled = bench::probe_luminance(developed_truth(run));
    const Calibration grid = bench::calibration_for_geometry(run.calibration, p.fisheye, p.width_px, p.height_px);
    const auto m =
        bench::score_luminance(bench::probe_luminance(p), &p.validity, scene, sampled, grid, apparent_sun(p.metadata));
    ASSERT_TRUE(m.sun_energy_err.has_value());
    ASSERT_TRUE(m.sun_sampling_err.has_value());
    ASSERT_TRUE(m.sun_merge_err.has_value());
    EXPECT_FALSE(m.sun_energy_lower_bound);
    EXPECT_LT(*m.sun_merge_err, 0.005) << "the merge's own error";
    EXPECT_GT(std::abs(*m.sun_sampling_err), 0.01) << "a one-pixel disc on a Bayer sensor";
    // Against the scene's truth the error is the two combined.
    const double against_scene = m.sun_energy_probe_lux / m.sun_energy_truth_lux - 1.0;
    EXPECT_NEAR(*m.sun_energy_err, std::abs(against_scene), 1e-9);
    EXPECT_GT(std::abs(against_scene), 0.01);
    EXPECT_NEAR(against_scene, *m.sun_sampling_err, 0.005);
}

TEST(EndToEnd, SunTooBrightForTheShortestFrameIsFlagged) {
    const ProbeRun run = capture({"2026-06-21T19:50:00Z", WeatherPreset::clear, 2.0e10}, "paper");
    const auto& m = run.result.probe.metadata;
    EXPECT_TRUE(has_flag(m, "sun_clipped"));
    const auto got = sun_energy(run.result.probe, run.calibration, apparent_sun(m), 5.0);
    EXPECT_TRUE(got.lower_bound);
    // The shortest frame the camera has was taken.
    double shortest = INFINITY;
    for (const auto& f : m.frames) shortest = std::min(shortest, exposure_factor(f.settings));
    EXPECT_DOUBLE_EQ(shortest, exposure_factor({16.0, 1.0 / 8000, 100}));
}

TEST(EndToEnd, PaperTakesMoreFramesAtLowSunAndDawnThanUnderAnOvercastNoon) {
    const ProbeRun overcast = capture({"2026-06-21T19:50:00Z", WeatherPreset::overcast}, "paper");
    const ProbeRun low_sun = capture({"2026-06-21T13:30:00Z"}, "paper");
    const ProbeRun dawn = capture({"2026-06-21T12:50:00Z"}, "paper");
    const auto n = [](const ProbeRun& r) { return r.result.probe.metadata.frames.size(); };
    EXPECT_GT(n(low_sun), n(overcast));
    EXPECT_GT(n(dawn), n(overcast));
    EXPECT_EQ(overcast.result.probe.metadata.frames.front().reason, "meter");
}

TEST(EndToEnd, PredictivePlansFromThePreviousProbeAndSkipsTheMeter) {
    CaptureSetup setup;
    setup.freeze_scene = true;
    const ProbeRun first = capture({"2026-06-21T19:50:00Z"}, setup);
    const auto& paper_meta = first.result.probe.metadata;
    ASSERT_TRUE(first.result.summary.valid());
    setup.strategy = "predictive";
    setup.previous = first.result.summary;
    const ProbeRun second = capture({"2026-06-21T19:51:00Z"}, setup);
    const auto& m = second.result.probe.metadata;
    EXPECT_FALSE(has_flag(m, "fell_back_to_paper"));
    EXPECT_LE(m.frames.size(), paper_meta.frames.size());
    for (const auto& f : m.frames) EXPECT_NE(f.reason, "meter");
    EXPECT_FALSE(has_flag(m, "sun_clipped"));
    // As good as the paper's probe on the sky: noise-free, both agree with the truth. With frames
    // 3 stops apart a pixel's best sample can be ~1100 DN, where the 4 DN step alone is 0.2%.
    const Comparison c = compare_with_truth(second, 5e-3);
    EXPECT_EQ(c.outside_tolerance, 0u) << c.worst_relative;
    const Comparison p = compare_with_truth(first, 5e-3);
    EXPECT_EQ(p.outside_tolerance, 0u) << p.worst_relative;
    // And the summary travels: a stale one falls back.
    setup.freeze_scene = false;
    const ProbeRun stale = capture({"2026-06-21T20:30:00Z"}, setup);
    EXPECT_TRUE(has_flag(stale.result.probe.metadata, "fell_back_to_paper"));
}

// At full resolution (a crop around the sun, the disc ~11 px across) the previous probe's summary says
// how bright the sky gets beyond the disc's reach: predictive's sun block stops there and the disc has
// a frame of its own, more than a valid window below the one before it. The sites between (the disc's
// edge) are read from that frame, and the sun's energy is the truth's within 1%.
TEST(EndToEnd, PredictivesOwnFrameForTheDiscHoldsTheSunWithinOnePercent) {
    CaptureSetup setup;
    setup.strategy = "paper";
    setup.freeze_scene = true;
    setup.sun_crop_px = 1024;  // the disc a hundredth of a percent of the sky: the percentiles are the sky's
    const ProbeRun first = capture({"2026-06-21T19:50:00Z"}, setup);
    ASSERT_GT(first.result.summary.beyond_disc_dn_per_exposure, 0.0);
    setup.strategy = "predictive";
    setup.previous = first.result.summary;
    const ProbeRun second = capture({"2026-06-21T19:51:00Z"}, setup);
    const auto& m = second.result.probe.metadata;
    ASSERT_FALSE(has_flag(m, "fell_back_to_paper"));
    ASSERT_FALSE(has_flag(m, "sun_clipped"));
    std::string shot;
    for (const auto& f : m.frames)
        shot +=
            " f/" + std::to_string(f.settings.f_number) + " " + std::to_string(f.settings.shutter_s) + " " + f.reason;
    for (const auto& f : m.flags) shot += " " + f;
    EXPECT_LT(m.frames.size(), first.result.probe.metadata.frames.size())
        << shot << " beyond " << first.result.summary.beyond_disc_dn_per_exposure << " peak "
        << first.result.summary.peak_dn_per_exposure << " high " << first.result.summary.high_dn_per_exposure;
    std::vector<double> factors;
    for (const auto& f : m.frames) factors.push_back(exposure_factor(f.settings));
    std::sort(factors.begin(), factors.end());
    ASSERT_GE(factors.size(), 2u);
    EXPECT_GT(std::log2(factors[1] / factors[0]), std::log2(9000.0 / 500.0));
    expect_sun_energy_within_one_percent(second, second.truth);
}

TEST(EndToEnd, MetadataDescribesTheCapture) {
    const ProbeRun run = capture({"2026-06-21T19:50:00Z"}, "fixed");
    const auto& m = run.result.probe.metadata;
    ASSERT_EQ(m.frames.size(), 7u);
    EXPECT_EQ(m.strategy, "fixed");
    EXPECT_EQ(m.calibration_id, run.calibration.id);
    EXPECT_TRUE(m.camera.simulated);
    EXPECT_FALSE(m.software_version.empty());
    ASSERT_TRUE(m.planning.has_value());
    EXPECT_TRUE(m.planning->valid());
    EXPECT_EQ(m.planning->white_level_dn, SimRigConfig{}.sensor.white_level_dn);  // plans for this camera's range
    EXPECT_NEAR(run.result.capture_s, duration_to_seconds(m.capture_end - m.capture_start), 1e-9);
    // Seven frames on the paper's rig: about 50 s (lag + exposure + transfer each; the last transfer is not counted).
    EXPECT_GT(run.result.capture_s, 40.0);
    EXPECT_LT(run.result.capture_s, 55.0);
    for (const auto& f : m.frames) {
        EXPECT_EQ(f.reason, "table_3_1");
        EXPECT_GE(f.saturated_sky_fraction, 0.0);
        EXPECT_LE(f.underexposed_sky_fraction, 1.0);
    }
    EXPECT_GT(m.sun.elevation_deg, 60.0);
    EXPECT_GE(run.result.cpu.analysis_ms, 0.0);
    EXPECT_GT(run.result.cpu.merge_ms, 0.0);
    EXPECT_GT(run.result.cpu.demosaic_ms, 0.0);
}

}  // namespace
}  // namespace skyprobe
