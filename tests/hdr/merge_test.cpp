#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <random>

#include "hdr/synthetic.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe {
namespace {

using test::Field;

std::size_t index_of(const Calibration& c, int x, int y) {
    return static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
}

std::vector<RawFrame> render_stack(const Calibration& c, const Field& field, const std::vector<ExposureSettings>& s,
                                   std::mt19937_64* rng) {
    std::vector<RawFrame> frames;
    UtcTime t{};
    for (const auto& e : s) {
        frames.push_back(test::render_frame(c, field, e, rng, 512, 16383, t));
        t += std::chrono::seconds(3);
    }
    return frames;
}

TEST(Merge, NoiseFreeSceneOf22StopsMatchesTruthWithinAThousandth) {
    const auto c = test::synthetic_calibration(320, 240, 2.0, 8.0);
    const Field field = test::log_uniform_field(320, 240, 4200.0, 1.8e10, 1);
    ASSERT_GE(std::log2(1.8e10 / 4200.0), 22.0);
    const auto frames = render_stack(c, field, test::seven_frame_bracket(), nullptr);
    const MergedMosaic m = test::merge_all(c, frames);
    std::uint64_t checked = 0;
    double worst = 0.0;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const auto i = index_of(c, x, y);
            if (m.validity[i] != static_cast<std::uint8_t>(Validity::valid)) {
                continue;
            }
            worst = std::max(worst, std::abs(m.value[i] / field[i] - 1.0));
            ++checked;
        }
    }
    EXPECT_LE(worst, 1e-3);
    const std::uint64_t inside = m.valid_pixels + m.saturated_all_pixels + m.underexposed_all_pixels;
    EXPECT_EQ(checked, m.valid_pixels);
    EXPECT_GT(static_cast<double>(m.valid_pixels), 0.95 * static_cast<double>(inside));
    EXPECT_EQ(m.motion_dropped_samples, 0u);
    EXPECT_EQ(m.numeric_fallback_pixels, 0u);
    EXPECT_EQ(m.frame_count, 7);
    EXPECT_EQ(m.shortest.shutter_s, 1.0 / 8192.0);
    EXPECT_EQ(m.longest.shutter_s, 2.0);
    EXPECT_EQ(m.f_numbers, (std::vector<double>{4.0, 16.0}));
}

// Per 3-stop radiance bin: the RMS relative error against the Cramér–Rao bound of the noise model
// (over the samples inside the thresholds), and against a hat-weighted merge of the same frames.
TEST(Merge, NoisyErrorIsNearTheInverseVarianceBoundAndBelowHatWeights) {
    const auto c = test::synthetic_calibration(640, 480, 2.0, 8.0);
    const Field field = test::log_uniform_field(640, 480, 6000.0, 1.5e10, 2);
    std::mt19937_64 rng(3);
    const auto settings = test::seven_frame_bracket();
    const auto frames = render_stack(c, field, settings, &rng);
    const MergedMosaic ours = test::merge_all(c, frames);
    MergeOptions hat_options;
    hat_options.weighting = MergeWeighting::hat;
    const MergedMosaic hat = test::merge_all(c, frames, hat_options);

    struct Bin {
        double ours = 0, hat = 0, bound = 0;
        int n = 0;
    };
    std::map<int, Bin> bins;
    const double g = c.noise.gain_electrons_per_dn;
    const double r2 = c.noise.read_noise_dn * c.noise.read_noise_dn;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const auto i = index_of(c, x, y);
            if (ours.validity[i] != 0 || hat.validity[i] != 0) {
                continue;
            }
            const double rho = test::rho_of_pixel(c, x, y);
            const double truth = field[i];
            double fisher = 0.0;
            for (const auto& s : settings) {
                const double e = exposure_factor(s) * c.vignetting_at(s.f_number, rho);
                const double mean_dn = truth * e;
                if (mean_dn >= 500.0 && mean_dn < 9000.0) {
                    fisher += e * e / (mean_dn / g + r2);
                }
            }
            if (fisher == 0.0) {
                continue;
            }
            Bin& b = bins[static_cast<int>(std::floor(std::log2(truth) / 3.0))];
            b.ours += std::pow(ours.value[i] / truth - 1.0, 2);
            b.hat += std::pow(hat.value[i] / truth - 1.0, 2);
            b.bound += 1.0 / fisher / (truth * truth);
            ++b.n;
        }
    }
    ASSERT_GE(bins.size(), 6u);
    double total_ours = 0, total_hat = 0;
    for (const auto& [key, b] : bins) {
        if (b.n < 2000) {
            continue;  // a partial bin at the ends of the range
        }
        const double rms_ours = std::sqrt(b.ours / b.n);
        const double rms_bound = std::sqrt(b.bound / b.n);
        const double rms_hat = std::sqrt(b.hat / b.n);
        SCOPED_TRACE("bin 2^" + std::to_string(3 * key) + " n=" + std::to_string(b.n));
        EXPECT_LE(rms_ours, 1.10 * rms_bound);
        EXPECT_LE(rms_ours, rms_hat);
        total_ours += b.ours;
        total_hat += b.hat;
    }
    EXPECT_LT(total_ours, total_hat);
}

// A stack whose frames differ in ISO: the same exposure at ISO 800 holds an eighth of the electrons
// of ISO 100's, and its read noise in DN is larger. Weighted by each frame's electrons, the merge
// stays near the Cramér–Rao bound of the per-ISO noise model, as near as a single-ISO stack: each
// sample's read-noise offset (merge.hpp) is its own ISO's.
TEST(Merge, MixedIsoStacksStayNearTheirInverseVarianceBound) {
    auto c = test::synthetic_calibration(480, 360, 2.0, 8.0);
    c.noise.per_iso = {{800, 0.25, 14.0}, {1600, 0.125, 22.0}};
    const Field field = test::log_uniform_field(480, 360, 6000.0, 1.5e8, 4);
    std::mt19937_64 rng(5);
    const std::vector<ExposureSettings> settings = {
        {4.0, 2.0, 100},        {4.0, 0.25, 800},       {4.0, 0.125, 1600},     {4.0, 0.25, 100},
        {4.0, 1.0 / 32.0, 800}, {4.0, 1.0 / 32.0, 100}, {16.0, 1.0 / 16.0, 100}};
    const auto frames = render_stack(c, field, settings, &rng);
    const MergedMosaic ours = test::merge_all(c, frames);
    double sum_ours = 0.0, sum_bound = 0.0;
    std::uint64_t n = 0;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const auto i = index_of(c, x, y);
            if (ours.validity[i] != 0) continue;
            const double rho = test::rho_of_pixel(c, x, y);
            const double truth = field[i];
            double fisher = 0.0;
            int samples = 0;
            for (const auto& s : settings) {
                const NoiseModel nm = c.noise.at_iso(s.iso);
                const double e = exposure_factor(s) * c.vignetting_at(s.f_number, rho);
                const double mean_dn = truth * e;
                if (mean_dn >= 500.0 && mean_dn < 9000.0) {
                    fisher += e * e / nm.variance_dn2(mean_dn);
                    ++samples;
                }
            }
            if (samples < 2) continue;  // where the ISOs mix
            sum_ours += std::pow(ours.value[i] / truth - 1.0, 2);
            sum_bound += 1.0 / fisher / (truth * truth);
            ++n;
        }
    }
    ASSERT_GT(n, 20000u);
    EXPECT_LE(std::sqrt(sum_ours / n), 1.10 * std::sqrt(sum_bound / n));
    EXPECT_LT(ours.motion_dropped_samples, n / 1000) << "noise taken for motion";
}

TEST(Merge, PixelsWithoutAValidSampleAreFlaggedWithDefinedValues) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    Field field(64 * 64, 1e6);
    const int bright_x = 32, bright_y = 32, dark_x = 20, dark_y = 30;
    field[index_of(c, bright_x, bright_y)] = 1e13;  // saturates even 1/8192 s at f/16
    field[index_of(c, dark_x, dark_y)] = 100.0;     // underexposed even at 2 s f/4
    const auto settings = test::seven_frame_bracket();
    const auto frames = render_stack(c, field, settings, nullptr);
    const MergedMosaic m = test::merge_all(c, frames);
    EXPECT_EQ(m.validity_at(bright_x, bright_y), Validity::saturated_all);
    EXPECT_EQ(m.validity_at(dark_x, dark_y), Validity::underexposed_all);
    EXPECT_EQ(m.saturated_all_pixels, 1u);
    EXPECT_EQ(m.underexposed_all_pixels, 1u);
    // Lower bound: the shortest frame's clipped reading (the white level), above its saturation threshold.
    const double rho_b = test::rho_of_pixel(c, bright_x, bright_y);
    const double e_short = exposure_factor(settings.back()) * c.vignetting_at(16.0, rho_b);
    const double threshold_bound = ExposureThresholds{}.scaled_to(16383).saturated_dn / e_short;
    EXPECT_NEAR(m.value_at(bright_x, bright_y) / ((16383 - 512) / e_short), 1.0, 1e-5);
    EXPECT_GT(m.value_at(bright_x, bright_y), 1.7 * threshold_bound);
    EXPECT_LT(m.value_at(bright_x, bright_y), 1e13);
    // The longest frame's estimate: 100 * 0.125 * V = ~12 DN, quantised.
    const double rho_d = test::rho_of_pixel(c, dark_x, dark_y);
    const double e_long = exposure_factor(settings.front()) * c.vignetting_at(4.0, rho_d);
    const double expected = std::round(100.0 * e_long) / e_long;
    EXPECT_NEAR(m.value_at(dark_x, dark_y) / expected, 1.0, 1e-5);
    EXPECT_EQ(m.validity_at(0, 0), Validity::outside_image);
    EXPECT_EQ(m.value_at(0, 0), 0.0f);
    EXPECT_GT(m.outside_pixels, 0u);
}

// A pixel saturated in every frame: its clipped readings are lower bounds of its radiance (a sensor's
// response is linear or compressive up to the clip), so the tightest is the largest (y - black)/e over
// the frames, normally the shortest frame's reading, up to 1.82x above the saturation threshold.
// The blacks differ per frame, and the shortest exposure is taken twice: where both clip, the
// second, with the lower black (more headroom below the white level), gives the tighter bound.
TEST(Merge, SaturatedEverywhereIsTheLargestClippedReadingOverItsExposure) {
    const auto c = test::synthetic_calibration(96, 64, 2.0, 8.0);
    const ExposureSettings shortest{16.0, 1.0 / 8192.0, 100};
    const double short_factor = exposure_factor(shortest);
    // Shortest-frame readings from 0.95x its saturation threshold (some pixels valid) to 4x the white level.
    Field field = test::log_uniform_field(96, 64, 0.95 * 9002.0 / short_factor, 4.0 * 16383.0 / short_factor, 11);
    auto settings = test::seven_frame_bracket();  // longest first, the shortest last
    settings.push_back(shortest);
    std::vector<RawFrame> frames;
    UtcTime t{};
    for (std::size_t k = 0; k < settings.size(); ++k) {
        const int black = k + 1 < settings.size() ? 512 + 64 * static_cast<int>(k) : 512;
        frames.push_back(test::render_frame(c, field, settings[k], nullptr, black, 16383, t));
        t += std::chrono::seconds(3);
    }
    const RawFrame& first_shortest = frames[frames.size() - 2];  // the first of the shortest frames
    ASSERT_EQ(exposure_factor(first_shortest.settings), short_factor);

    // The expected bound (the largest saturated reading over its exposure), and the naive one (the
    // threshold over the shortest frame's exposure), which the merge must beat.
    auto expected_bound = [&](const std::vector<RawFrame>& stack, std::size_t i, int x, int y) {
        double best = 0.0;
        for (const auto& f : stack) {
            const double d = f.cfa_dn[i] - f.black_level_dn;
            const double e =
                exposure_factor(f.settings) * c.vignetting_at(f.settings.f_number, test::rho_of_pixel(c, x, y));
            if (d >= ExposureThresholds{}.scaled_to(f.white_level_dn).saturated_dn) best = std::max(best, d / e);
        }
        return best;
    };
    MergeOptions options;
    options.sun_region = SunRegion{30.0, 30.0, 12.0};  // part of them through the sun region's scalar path
    const MergedMosaic m = test::merge_all(c, frames, options);
    int saturated = 0, tighter = 0, another_frame_wins = 0;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            if (m.validity_at(x, y) != Validity::saturated_all) continue;
            ++saturated;
            const auto i = index_of(c, x, y);
            const double e_short = short_factor * c.vignetting_at(16.0, test::rho_of_pixel(c, x, y));
            const double naive_bound = ExposureThresholds{}.scaled_to(16383).saturated_dn / e_short;
            const double bound = expected_bound(frames, i, x, y);
            ASSERT_NEAR(m.value_at(x, y) / bound, 1.0, 1e-5) << x << "," << y;
            ASSERT_GE(m.value_at(x, y), naive_bound * (1.0 - 1e-5)) << x << "," << y;
            // Noise free: the reading is the truth rounded to a DN, or clipped below it.
            ASSERT_LE(m.value_at(x, y), field[i] * (1.0 + 1e-4)) << x << "," << y;
            tighter += m.value_at(x, y) > 1.5 * naive_bound ? 1 : 0;
            const double first_d = first_shortest.cfa_dn[i] - first_shortest.black_level_dn;
            another_frame_wins += bound > first_d / e_short * (1.0 + 1e-3) ? 1 : 0;
        }
    }
    EXPECT_GT(saturated, 1500);
    EXPECT_GT(tighter, saturated / 2);  // fails with the naive bound
    EXPECT_GT(another_frame_wins, saturated / 4);
    EXPECT_EQ(m.saturated_all_pixels, static_cast<std::uint64_t>(saturated));

    // The double reference implements the same rule.
    const auto ref = test::reference_merge(c, frames, options);
    for (std::size_t i = 0; i < ref.size(); ++i) {
        ASSERT_EQ(m.validity[i], static_cast<std::uint8_t>(ref[i].validity)) << "pixel " << i;
        if (ref[i].validity == Validity::saturated_all) {
            ASSERT_NEAR(m.value[i] / ref[i].value, 1.0, 1e-5) << "pixel " << i;
        }
    }
    // A maximum: the order of the frames does not change it, to the bit.
    std::vector<RawFrame> reversed(frames.rbegin(), frames.rend());
    const MergedMosaic r = test::merge_all(c, reversed, options);
    for (std::size_t i = 0; i < m.value.size(); ++i) {
        if (m.validity[i] != static_cast<std::uint8_t>(Validity::saturated_all)) continue;
        ASSERT_EQ(r.validity[i], m.validity[i]) << "pixel " << i;
        ASSERT_EQ(r.value[i], m.value[i]) << "pixel " << i;
    }
    // Both kernels, both orders, with and without the sun region: bit for bit.
    if (merge_avx2_available()) {
        for (const auto* stack : {&frames, &reversed}) {
            for (const bool sun : {false, true}) {
                MergeOptions scalar_options, avx2_options;
                scalar_options.kernel = MergeKernel::scalar;
                avx2_options.kernel = MergeKernel::avx2;
                if (sun) scalar_options.sun_region = avx2_options.sun_region = options.sun_region;
                const MergedMosaic a = test::merge_all(c, *stack, scalar_options);
                const MergedMosaic b = test::merge_all(c, *stack, avx2_options);
                EXPECT_EQ(a.validity, b.validity);
                EXPECT_EQ(a.value, b.value);
            }
        }
    }

    // A compressive response above a knee (the clip comes later than a linear sensor's): still below the truth.
    auto compressed = frames;
    for (auto& f : compressed) {
        for (auto& v : f.cfa_dn) {
            const int d = v - f.black_level_dn;
            if (d > 6000) v = static_cast<std::uint16_t>(std::min(f.black_level_dn + 6000 + (d - 6000) / 2, 16383));
        }
    }
    const MergedMosaic k = test::merge_all(c, compressed, options);
    int compressed_saturated = 0;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            if (k.validity_at(x, y) != Validity::saturated_all) continue;
            ++compressed_saturated;
            ASSERT_LE(k.value_at(x, y), field[index_of(c, x, y)] * (1.0 + 1e-4)) << x << "," << y;
            ASSERT_NEAR(k.value_at(x, y) / expected_bound(compressed, index_of(c, x, y), x, y), 1.0, 1e-5);
        }
    }
    EXPECT_GT(compressed_saturated, 1000);
}

// The saturated bound shares its slot with the underexposed fallback. A pixel saturated in some frames and
// underexposed in the others, with no valid sample, stays underexposed_all with the longest underexposed
// frame's estimate whichever frame comes first: that estimate is a (noisy) measurement, the bound only says
// "brighter than". Two ways to get there: something moved between the frames, or a static pixel in a gap
// of the bracket wider than the valid range (saturated at 1/32 s f/4, underexposed at 1/8192 s f/16).
TEST(Merge, SaturatedInSomeFramesAndUnderexposedInOthersKeepsTheUnderexposedEstimate) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    Field bright(64 * 64, 1e6), dark(64 * 64, 1e6), gap(64 * 64, 1e6);
    std::vector<std::pair<int, int>> pixels;
    for (int x = 20; x < 30; ++x) {
        pixels.emplace_back(x, 30);
        bright[index_of(c, x, 30)] = 1e13;  // saturated in both frames below
        dark[index_of(c, x, 30)] = 2e3;     // underexposed in both (~4 DN at 1/32 s f/4)
        gap[index_of(c, x, 30)] = 2e8;      // saturated at 1/32 s f/4, ~90 DN at 1/8192 s f/16
    }
    const ExposureSettings long_s{4.0, 1.0 / 32.0, 100}, short_s{16.0, 1.0 / 8192.0, 100};
    const RawFrame short_bright = test::render_frame(c, bright, short_s, nullptr);
    const RawFrame long_dark = test::render_frame(c, dark, long_s, nullptr);
    const RawFrame long_gap = test::render_frame(c, gap, long_s, nullptr);
    const RawFrame short_gap = test::render_frame(c, gap, short_s, nullptr);
    const std::vector<std::vector<RawFrame>> stacks = {
        {short_bright, long_dark}, {long_dark, short_bright}, {long_gap, short_gap}, {short_gap, long_gap}};
    for (std::size_t s = 0; s < stacks.size(); ++s) {
        const RawFrame& under = s < 2 ? long_dark : short_gap;
        for (const auto kernel : {MergeKernel::scalar, MergeKernel::automatic}) {
            MergeOptions o;
            o.kernel = kernel;
            const MergedMosaic m = test::merge_all(c, stacks[s], o);
            const auto ref = test::reference_merge(c, stacks[s], o);
            for (const auto& [x, y] : pixels) {
                SCOPED_TRACE("stack " + std::to_string(s) + " at " + std::to_string(x));
                ASSERT_EQ(m.validity_at(x, y), Validity::underexposed_all);
                const double e = exposure_factor(under.settings) *
                                 c.vignetting_at(under.settings.f_number, test::rho_of_pixel(c, x, y));
                const double estimate = (under.cfa_dn[index_of(c, x, y)] - under.black_level_dn) / e;
                ASSERT_GT(estimate, 0.0);
                EXPECT_NEAR(m.value_at(x, y) / estimate, 1.0, 1e-5);
                EXPECT_NEAR(m.value_at(x, y) / ref[index_of(c, x, y)].value, 1.0, 1e-5);
            }
        }
    }
}

TEST(Merge, MotionDropsAMovingBlobAndAlmostNothingOnAStaticNoisyScene) {
    const auto c = test::synthetic_calibration(256, 256, 2.0, 8.0);
    // 4e4..4e5: the reference frame (1/4 s f/4) is valid everywhere, and one or both others too.
    const Field field = test::log_uniform_field(256, 256, 4e4, 4e5, 4);
    std::mt19937_64 rng(5);
    const std::vector<ExposureSettings> settings = {{4.0, 0.25, 100}, {4.0, 1.0 / 32.0, 100}, {4.0, 0.125, 100}};
    auto static_frames = render_stack(c, field, settings, &rng);
    MergeOptions options;
    options.reference_time = static_frames[0].exposure_start;  // frame 0 is the reference
    const MergedMosaic still = test::merge_all(c, static_frames, options);
    const double samples = 3.0 * static_cast<double>(still.valid_pixels);
    EXPECT_LE(static_cast<double>(still.motion_dropped_samples), 1e-3 * samples);

    // A cloud: a disc 3x brighter in frames 1 and 2 only.
    Field moved = field;
    std::uint64_t blob_pixels = 0;
    for (int y = 0; y < 256; ++y) {
        for (int x = 0; x < 256; ++x) {
            if (std::hypot(x - 100.0, y - 120.0) < 20.0) {
                moved[index_of(c, x, y)] *= 3.0;
                ++blob_pixels;
            }
        }
    }
    std::mt19937_64 rng2(6);
    std::vector<RawFrame> frames;
    frames.push_back(test::render_frame(c, field, settings[0], &rng2, 512, 16383, UtcTime{}));
    frames.push_back(test::render_frame(c, moved, settings[1], &rng2, 512, 16383, UtcTime{} + std::chrono::seconds(3)));
    frames.push_back(test::render_frame(c, moved, settings[2], &rng2, 512, 16383, UtcTime{} + std::chrono::seconds(6)));
    const MergedMosaic m = test::merge_all(c, frames, options);
    EXPECT_GE(static_cast<double>(m.motion_dropped_samples), 0.9 * static_cast<double>(blob_pixels));
    // Inside the blob the reference frame's radiance survives.
    int near_truth = 0, blob_valid = 0;
    for (int y = 0; y < 256; ++y) {
        for (int x = 0; x < 256; ++x) {
            const auto i = index_of(c, x, y);
            if (std::hypot(x - 100.0, y - 120.0) < 19.0 && m.validity[i] == 0) {
                ++blob_valid;
                near_truth += std::abs(m.value[i] / field[i] - 1.0) < 0.2 ? 1 : 0;
            }
        }
    }
    ASSERT_GT(blob_valid, 1000);
    EXPECT_GT(near_truth, 0.98 * blob_valid);

    std::uint64_t ref_dropped = 0;
    test::reference_merge(c, frames, options, &ref_dropped);
    EXPECT_EQ(m.motion_dropped_samples, ref_dropped);
}

// Random stacks over 40 stops of radiance: random exposure orders, duplicates, single frames, all
// saturated and all dark pixels, noise on. The streamed float merge equals the double two-pass
// reference within 1e-5 and never produces NaN/Inf.
TEST(Merge, PropertyRandomStacksMatchTheDoubleReference) {
    std::mt19937_64 rng(7);
    const double f_numbers[] = {1.0, 2.0, 4.0, 8.0, 16.0};
    const int isos[] = {100, 400, 1600, 6400, 25600, 102400};
    for (int trial = 0; trial < 24; ++trial) {
        SCOPED_TRACE("trial " + std::to_string(trial));
        const auto c = test::synthetic_calibration(96, 64, 0.5 + trial * 0.3, 1.0 + trial * 0.7);
        auto cal = c;
        cal.vignetting.push_back({1.0, {1.0, -0.1, -0.2}});
        cal.vignetting.push_back({2.0, {1.0, 0.0, -0.25}});
        cal.vignetting.push_back({8.0, {1.0, 0.0, -0.1}});
        const Field field = test::log_uniform_field(96, 64, 1e-4, 1e10, 100 + trial);
        const int n_frames = trial % 5 == 0 ? 1 : 2 + static_cast<int>(rng() % 6);
        std::vector<ExposureSettings> settings;
        std::uniform_real_distribution<double> log_t(std::log(1e-4), std::log(3600.0));
        for (int k = 0; k < n_frames; ++k) {
            if (k > 0 && rng() % 4 == 0) {
                settings.push_back(settings[rng() % settings.size()]);  // a duplicate exposure
                continue;
            }
            settings.push_back({f_numbers[rng() % 5], std::exp(log_t(rng)), isos[rng() % 6]});
        }
        std::vector<RawFrame> frames;
        UtcTime t{};
        for (const auto& s : settings) {
            const int white = 4095 + static_cast<int>(rng() % 3) * 6144;  // 12-, ~13.6- and 16-bit ranges
            const int black = static_cast<int>(rng() % static_cast<unsigned>(white / 8));
            frames.push_back(test::render_frame(cal, field, s, &rng, black, std::min(white, 65535), t));
            t += seconds_to_duration(s.shutter_s + 0.5);
        }
        MergeOptions options;
        options.reference_time = UtcTime{} + seconds_to_duration(static_cast<double>(rng() % 10));
        if (trial % 2 == 1) {  // a sun region somewhere, partly outside the circle in some trials
            options.sun_region = SunRegion{static_cast<double>(rng() % 96), static_cast<double>(rng() % 64),
                                           4.0 + static_cast<double>(rng() % 30)};
        }
        const MergedMosaic m = test::merge_all(cal, frames, options);
        std::uint64_t ref_dropped = 0;
        const auto ref = test::reference_merge(cal, frames, options, &ref_dropped);
        int mismatches = 0, borderline = 0;
        for (std::size_t i = 0; i < ref.size(); ++i) {
            ASSERT_TRUE(std::isfinite(m.value[i])) << "pixel " << i;
            if (ref[i].borderline_motion) {
                ++borderline;
                continue;
            }
            if (ref[i].negative_weight && m.validity[i] == static_cast<std::uint8_t>(ref[i].validity)) {
                EXPECT_NEAR(m.value[i] / ref[i].value, 1.0, 1e-3) << "pixel " << i;
                continue;
            }
            if (m.validity[i] != static_cast<std::uint8_t>(ref[i].validity)) {
                ++mismatches;
                continue;
            }
            if (ref[i].validity == Validity::outside_image) {
                EXPECT_EQ(m.value[i], 0.0f);
                continue;
            }
            const double tol = 1e-5 * std::abs(ref[i].value) + 1e-30;
            if (std::abs(m.value[i] - ref[i].value) > tol) {
                ++mismatches;
                ADD_FAILURE() << "pixel " << i << " merged " << m.value[i] << " reference " << ref[i].value;
                if (mismatches > 5) {
                    return;
                }
            }
        }
        EXPECT_EQ(mismatches, 0);
        EXPECT_LE(borderline, 2);
        if (borderline == 0) {
            EXPECT_EQ(m.motion_dropped_samples, ref_dropped);
        }
    }
}

TEST(Merge, ScalarAndAvx2KernelsAgreeBitForBit) {
    if (!merge_avx2_available()) {
        GTEST_SKIP() << "no AVX2 on this CPU";
    }
    const auto c = test::synthetic_calibration(203 * 2, 77 * 2, 2.0, 8.0);  // odd span lengths exercise tails
    Field field = test::log_uniform_field(c.width_px, c.height_px, 1e2, 1e11, 8);
    std::mt19937_64 rng(9);
    auto frames = render_stack(c, field, test::seven_frame_bracket(), &rng);
    // Some motion, so the conflict path runs in both kernels.
    for (std::size_t i = 0; i < field.size(); i += 7) {
        field[i] *= 4.0;
    }
    frames.push_back(
        test::render_frame(c, field, {4.0, 1.0 / 32.0, 100}, &rng, 512, 16383, UtcTime{} + std::chrono::seconds(30)));
    MergeOptions scalar_options;
    scalar_options.kernel = MergeKernel::scalar;
    MergeOptions avx2_options;
    avx2_options.kernel = MergeKernel::avx2;
    avx2_options.threads = 1;
    const auto a = test::merge_all(c, frames, scalar_options);
    const auto b = test::merge_all(c, frames, avx2_options);
    ASSERT_GT(a.motion_dropped_samples, 100u);
    EXPECT_EQ(a.motion_dropped_samples, b.motion_dropped_samples);
    EXPECT_EQ(a.validity, b.validity);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < a.value.size(); ++i) {
        if (a.value[i] != b.value[i] && differ++ < 3) {
            std::string samples;
            for (const auto& f : frames) samples += std::to_string(f.cfa_dn[i]) + " ";
            ADD_FAILURE() << "pixel " << i << " x=" << i % c.width_px << " scalar " << a.value[i] << " avx2 "
                          << b.value[i] << " validity " << int(a.validity[i]) << "/" << int(b.validity[i]) << " raw "
                          << samples;
        }
    }
    EXPECT_EQ(differ, 0u);

    // With a sun region over part of the moving pixels (its rows split into fast path, scalar
    // region, fast path): still bit for bit, and its conflicts resolved by the other rule.
    scalar_options.sun_region = avx2_options.sun_region = SunRegion{151.5, 80.0, 37.0};
    const auto a_sun = test::merge_all(c, frames, scalar_options);
    const auto b_sun = test::merge_all(c, frames, avx2_options);
    EXPECT_EQ(a_sun.motion_dropped_samples, b_sun.motion_dropped_samples);
    EXPECT_EQ(a_sun.validity, b_sun.validity);
    EXPECT_EQ(a_sun.value, b_sun.value);
    EXPECT_NE(a_sun.value, a.value);
}

// The paper's bracket on its 2004 timing: the f/16 1/8192 s frame, the only one in which the disc is
// unsaturated, comes last, tens of seconds after the long frames. Where the disc has moved onto
// pixels that were sky in the long frames, the nearest-reference rule kept the sky and lost the
// disc; inside the sun's region the shortest frame wins instead.
TEST(Merge, SunRegionKeepsTheShortestFramesDiscWhereItMovedAfterTheLongFrames) {
    const auto c = test::synthetic_calibration(128, 128, 2.0, 8.0);
    const Field sky(128 * 128, 1e5);  // valid only at 1/4 s f/4, underexposed in the shortest frame
    auto with_disc = [&](double cx, double cy) {
        Field f = sky;
        for (int y = 0; y < 128; ++y) {
            for (int x = 0; x < 128; ++x) {
                if (std::hypot(x + 0.5 - cx, y + 0.5 - cy) <= 3.0) f[index_of(c, x, y)] = 1e10;
            }
        }
        return f;
    };
    const Field early = with_disc(60.0, 64.0), late = with_disc(64.0, 64.0);
    // A cloud edge outside the region moves too: there the reference frame's sky must still win.
    auto with_cloud = [&](Field f) {
        for (int y = 20; y < 30; ++y) {
            for (int x = 20; x < 30; ++x) f[index_of(c, x, y)] = 3e5;
        }
        return f;
    };
    // The last two frames both see the disc unsaturated (1/6400 and 1/8192 s at f/16), at two
    // positions: the earlier one must not survive where the later one reads underexposed sky.
    auto settings = test::seven_frame_bracket();
    settings[5] = {16.0, 1.0 / 6400.0, 100};
    const std::vector<Field> scene = {early,           early, early, early, early, with_cloud(with_disc(62.0, 64.0)),
                                      with_cloud(late)};
    std::vector<RawFrame> frames;
    UtcTime t{};
    for (std::size_t k = 0; k < settings.size(); ++k) {
        frames.push_back(test::render_frame(c, scene[k], settings[k], nullptr, 512, 16383, t));
        t += std::chrono::seconds(6);
    }
    auto disc_sum = [&](const MergedMosaic& m) {
        double sum = 0.0;
        for (int y = 56; y < 72; ++y) {
            for (int x = 52; x < 72; ++x) {
                if (m.validity_at(x, y) == Validity::valid && m.value_at(x, y) > 1e8) sum += m.value_at(x, y);
            }
        }
        return sum;
    };
    double truth = 0.0;
    for (std::size_t i = 0; i < late.size(); ++i) truth += late[i] > 1e8 ? late[i] : 0.0;

    MergeOptions old_rule;
    const MergedMosaic before = test::merge_all(c, frames, old_rule);
    MergeOptions sun_rule;
    sun_rule.sun_region = SunRegion{62.0, 64.0, 9.0};
    const MergedMosaic after = test::merge_all(c, frames, sun_rule);

    // Without the sun-region rule the disc is kept where the early and late positions overlap, and
    // the middle frame's.
    EXPECT_GT(std::abs(disc_sum(before) / truth - 1.0), 0.2);
    EXPECT_NEAR(disc_sum(after) / truth, 1.0, 1e-3);
    // The disc is nearly all of the region's value; the 1/6400 s frame shares it where both saw it.
    ASSERT_TRUE(after.sun_region_shortest_share.has_value());
    EXPECT_GT(*after.sun_region_shortest_share, 0.5);
    EXPECT_LT(*after.sun_region_shortest_share, 1.0);
    EXPECT_FALSE(before.sun_region_shortest_share.has_value());  // no region
    for (int y = 0; y < 128; ++y) {
        for (int x = 0; x < 128; ++x) {
            if (late[index_of(c, x, y)] < 1e8) {
                ASSERT_LT(after.value_at(x, y), 1e8) << "a disc of another moment at " << x << "," << y;
            }
        }
    }
    for (int y = 0; y < 128; ++y) {
        for (int x = 0; x < 128; ++x) {
            if (sun_rule.sun_region->contains(x, y)) continue;
            ASSERT_EQ(after.value_at(x, y), before.value_at(x, y)) << "outside the region at " << x << "," << y;
            ASSERT_EQ(after.validity_at(x, y), before.validity_at(x, y));
        }
    }
    EXPECT_NEAR(after.value_at(25, 25) / 1e5, 1.0, 1e-3);  // the cloud came after the reference frame
    EXPECT_LT(after.motion_dropped_samples, before.motion_dropped_samples + 64);
    std::uint64_t ref_dropped = 0;
    const auto ref = test::reference_merge(c, frames, sun_rule, &ref_dropped);
    EXPECT_EQ(after.motion_dropped_samples, ref_dropped);
    for (std::size_t i = 0; i < ref.size(); ++i) {
        ASSERT_EQ(after.validity[i], static_cast<std::uint8_t>(ref[i].validity)) << "pixel " << i;
        if (ref[i].validity == Validity::valid) {
            ASSERT_NEAR(after.value[i] / ref[i].value, 1.0, 1e-5) << "pixel " << i;
        }
    }
}

// A cloud dims the sun's region between the long frames and the shortest one (the paper's bracket
// ends on the f/16 1/8192 s frame). Where that frame reads below its floor, a longer frame's valid
// sample of the brighter moment would stand in for the sun's moment unchallenged if it were tested
// against the floor rather than the reading: +150% here. Against the reading it is
// dropped, and the pixel keeps the authority's own reading over its exposure. A patch of the region
// that did not change keeps its valid sample: the two-sided test does not trigger on noise.
TEST(Merge, SunRegionDropsALongerFramesBrighterMomentWhereTheShortestReadsBelowItsFloor) {
    const auto c = test::synthetic_calibration(128, 128, 2.0, 8.0);
    const double bright = 1e9, dim = 4e8;  // f/16: 3815 DN at 1/1024 s; 477 and 191 DN at 1/8192 s
    auto patch = [&](int x, int y, double cx) { return std::hypot(x + 0.5 - cx, y + 0.5 - 64.0) <= 6.0; };
    auto scene = [&](double dimming_patch) {
        Field f(128 * 128, 1e5);  // sky: valid at 1/4 s f/4, underexposed in the two shortest frames
        for (int y = 0; y < 128; ++y) {
            for (int x = 0; x < 128; ++x) {
                if (patch(x, y, 52.0)) f[index_of(c, x, y)] = dimming_patch;
                if (patch(x, y, 76.0)) f[index_of(c, x, y)] = bright;  // static
            }
        }
        return f;
    };
    const Field early = scene(bright), late = scene(dim);
    const auto settings = test::seven_frame_bracket();
    std::mt19937_64 rng(11);
    std::vector<RawFrame> frames;
    UtcTime t{};
    for (std::size_t k = 0; k < settings.size(); ++k) {
        frames.push_back(
            test::render_frame(c, k + 1 < settings.size() ? early : late, settings[k], &rng, 512, 16383, t));
        t += std::chrono::seconds(6);
    }
    MergeOptions options;
    options.sun_region = SunRegion{64.0, 64.0, 20.0};
    for (const bool reversed : {false, true}) {  // the authority last (drop_contradicted) or first (sun_row)
        SCOPED_TRACE(reversed ? "shortest frame first" : "shortest frame last");
        const std::vector<RawFrame> stack = reversed ? std::vector<RawFrame>(frames.rbegin(), frames.rend()) : frames;
        const MergedMosaic m = test::merge_all(c, stack, options);
        double dimmed_sum = 0.0, static_sum = 0.0;
        int dimmed_px = 0, static_px = 0;
        for (int y = 0; y < 128; ++y) {
            for (int x = 0; x < 128; ++x) {
                if (patch(x, y, 52.0)) {
                    ASSERT_EQ(m.validity_at(x, y), Validity::underexposed_all) << x << "," << y;
                    dimmed_sum += m.value_at(x, y);
                    ++dimmed_px;
                } else if (patch(x, y, 76.0)) {
                    ASSERT_EQ(m.validity_at(x, y), Validity::valid) << x << "," << y;
                    static_sum += m.value_at(x, y);
                    ++static_px;
                }
            }
        }
        ASSERT_GT(dimmed_px, 100);
        // The truth at the shortest frame's moment, within its readings' noise (~7% per pixel).
        EXPECT_NEAR(dimmed_sum / (dim * dimmed_px), 1.0, 0.02);
        EXPECT_NEAR(static_sum / (bright * static_px), 1.0, 0.01);
        EXPECT_GE(m.motion_dropped_samples, static_cast<std::uint64_t>(dimmed_px));
        // The dimmed patch rests on readings below the floor, the static one on 1/1024 s: mixed moments.
        ASSERT_TRUE(m.sun_region_shortest_share.has_value());
        EXPECT_LT(*m.sun_region_shortest_share, 0.01);
        test::expect_matches_reference_and_kernels_agree(c, stack, options, m);
    }
}

// Where the shortest frame and an 8x longer one are both valid, the shortest frame's part of each
// estimate is its inverse-variance weight, about 1/9: the region's value then mostly rests on the
// longer frame (another moment). Alone, the shortest frame carries all of it.
TEST(Merge, SunRegionShortestShareIsTheShortestFramesPartOfTheEstimate) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    const Field field(64 * 64, 2e9);  // f/16: ~954 DN at 1/8192 s, ~7630 DN at 1/1024 s, both valid
    const RawFrame longer = test::render_frame(c, field, {16.0, 1.0 / 1024.0, 100}, nullptr);
    const RawFrame shortest = test::render_frame(c, field, {16.0, 1.0 / 8192.0, 100}, nullptr);
    MergeOptions options;
    options.sun_region = SunRegion{32.0, 32.0, 10.0};
    const MergedMosaic both = test::merge_all(c, {longer, shortest}, options);
    ASSERT_TRUE(both.sun_region_shortest_share.has_value());
    // Weights e - u with u = r²g/x: (e_s - u) / (e_s + e_l - 2u), e_l = 8 e_s.
    double expected_num = 0.0, expected_den = 0.0;
    for (int y = 0; y < 64; ++y) {
        for (int x = 0; x < 64; ++x) {
            if (!options.sun_region->contains(x, y) || test::rho_of_pixel(c, x, y) > 1.0) continue;
            const double e_s = exposure_factor(shortest.settings) * c.vignetting_at(16.0, test::rho_of_pixel(c, x, y));
            const double u = 64.0 * 2.0 / 2e9;
            expected_num += 2e9 * (e_s - u) / (9.0 * e_s - 2.0 * u);
            expected_den += 2e9;
        }
    }
    EXPECT_NEAR(*both.sun_region_shortest_share, expected_num / expected_den, 2e-3);
    EXPECT_LT(*both.sun_region_shortest_share, 1.0 / 9.0);  // read noise weighs the short frame down
    EXPECT_GT(*both.sun_region_shortest_share, 0.09);
    const MergedMosaic alone = test::merge_all(c, {shortest}, options);
    EXPECT_NEAR(*alone.sun_region_shortest_share, 1.0, 1e-6);
    MergeOptions hat = options;
    hat.weighting = MergeWeighting::hat;
    EXPECT_FALSE(test::merge_all(c, {longer, shortest}, hat).sun_region_shortest_share.has_value());
    EXPECT_FALSE(test::merge_all(c, {longer, shortest}).sun_region_shortest_share.has_value());
}

TEST(Merge, RejectsBadFramesWithMessagesThatNameTheCause) {
    const auto c = test::synthetic_calibration(64, 48);
    const Field field(64 * 48, 1e5);
    const RawFrame good = test::render_frame(c, field, {4.0, 0.25, 100}, nullptr);
    StreamingMerger m(c, 64, 48);
    auto expect_rejected = [&](RawFrame f, const std::string& needle) {
        try {
            m.add(f);
            ADD_FAILURE() << "accepted a frame that should fail with '" << needle << "'";
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
        }
    };
    RawFrame f = good;
    f.settings.shutter_s = std::nan("");
    expect_rejected(f, "shutter_s");
    f.settings.shutter_s = std::numeric_limits<double>::infinity();
    expect_rejected(f, "shutter_s");
    f.settings.shutter_s = 0.0;
    expect_rejected(f, "shutter_s");
    f.settings.shutter_s = -1.0;
    expect_rejected(f, "shutter_s");
    f = good;
    f.settings.f_number = std::nan("");
    expect_rejected(f, "f_number");
    f = good;
    f.settings.iso = 0;
    expect_rejected(f, "iso");
    f = good;
    f.width_px = 32;
    expect_rejected(f, "size");
    f = good;
    f.cfa_dn.resize(10);
    expect_rejected(f, "samples");
    f = good;
    f.black_level_dn = 20000;
    expect_rejected(f, "black_level_dn");
    f = good;
    f.settings.f_number = 2.8;  // interpolated between calibrated apertures: accepted
    EXPECT_NO_THROW(m.add(f));
    f = good;
    f.cfa = CfaPattern::from_name("BGGR");
    expect_rejected(f, "CFA");
    EXPECT_EQ(m.frames_added(), 1);
    EXPECT_NO_THROW(m.add(good));
    EXPECT_EQ(m.finish().frame_count, 2);
    EXPECT_THROW(m.add(good), std::logic_error);

    EXPECT_THROW(StreamingMerger(c, 66, 48), std::invalid_argument);
    MergeOptions low_k;
    low_k.motion_k_sigma = 1.0;
    EXPECT_THROW(StreamingMerger(c, 64, 48, low_k), std::invalid_argument);
    auto no_vignetting = c;
    no_vignetting.vignetting.clear();
    StreamingMerger m2(no_vignetting, 64, 48);
    EXPECT_THROW(m2.add(good), std::invalid_argument);
    StreamingMerger m3(c, 64, 48);
    EXPECT_THROW(m3.finish(), std::logic_error);
    MergeOptions bad_sun;
    bad_sun.sun_region = SunRegion{std::nan(""), 10.0, 5.0};
    EXPECT_THROW(StreamingMerger(c, 64, 48, bad_sun), std::invalid_argument);
    bad_sun.sun_region = SunRegion{10.0, 10.0, -1.0};
    EXPECT_THROW(StreamingMerger(c, 64, 48, bad_sun), std::invalid_argument);
}

}  // namespace
}  // namespace skyprobe
