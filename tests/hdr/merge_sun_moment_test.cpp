// The sun's region when clouds move during the bracket: which readings describe the sun's moment, and
// how much the region's value depends on a moment the shortest frame could not measure.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hdr/synthetic.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe {
namespace {

using test::Field;

std::size_t index_of(const Calibration& c, int x, int y) {
    return static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
}

// The seven-frame bracket, longest first, 7 s apart: the first `frames_before` see `before`, the
// rest `after` (a cloud crossing mid-bracket).
std::vector<RawFrame> two_moment_bracket(const Calibration& c, const Field& before, const Field& after,
                                         std::size_t frames_before, std::uint64_t seed) {
    const auto settings = test::seven_frame_bracket();
    std::mt19937_64 rng(seed);
    std::vector<RawFrame> frames;
    UtcTime t{};
    for (std::size_t k = 0; k < settings.size(); ++k) {
        frames.push_back(test::render_frame(c, k < frames_before ? before : after, settings[k], &rng, 512, 16383, t));
        t += std::chrono::seconds(7);
    }
    return frames;
}

MergeOptions sun_region_options() {
    MergeOptions options;
    options.sun_region = SunRegion{64.0, 64.0, 20.0};
    return options;
}

// fast_clouds' circumsolar ring at 1200x800, in miniature: a patch of the sun's region that a cloud
// brightens while the longer frames are taken (their one valid frame, 1/16 s f/16, sees 1.5x the
// sun's moment) and that the three shortest frames, all below their floor, see at the sun's moment.
// The 1/8192 s frame reads 4 DN there against 8 DN of read noise. Its reading over its exposure,
// clamped at zero, comes out ~40% high on average; the 1/1024 s and 1/128 s readings of the same
// moment (32 and 256 DN) agree with it and give the moment's radiance to a few percent per pixel.
TEST(MergeSunMoment, AValidSampleOfAnotherMomentGivesWayToTheMomentsCombinedReadingsNotTheShortestAlone) {
    const auto c = test::synthetic_calibration(128, 128, 2.0, 8.0);
    const double moment = 4.0 * 2097152.0;  // the 1/8192 s f/16 frame (factor 2^-21) reads 4 DN
    const double other = 1.5 * moment;      // 1/16 s f/16 reads 3072 DN: valid, and another moment
    auto in_patch = [](int x, int y) { return std::hypot(x + 0.5 - 64.0, y + 0.5 - 64.0) <= 16.0; };
    Field before(128 * 128, 1e5), after(128 * 128, 1e5);
    for (int y = 0; y < 128; ++y) {
        for (int x = 0; x < 128; ++x) {
            if (!in_patch(x, y)) continue;
            before[index_of(c, x, y)] = other;
            after[index_of(c, x, y)] = moment;
        }
    }
    const std::vector<RawFrame> frames = two_moment_bracket(c, before, after, 4, 23);  // factors 2^-3 ... 2^-21
    const MergeOptions options = sun_region_options();
    const MergedMosaic m = test::merge_all(c, frames, options);
    double sum = 0.0, shortest_alone = 0.0;
    int px = 0;
    const double e_shortest = exposure_factor(frames.back().settings);
    for (int y = 0; y < 128; ++y) {
        for (int x = 0; x < 128; ++x) {
            if (!in_patch(x, y)) continue;
            const std::size_t i = index_of(c, x, y);
            ASSERT_EQ(m.validity_at(x, y), Validity::underexposed_all) << x << "," << y;
            sum += m.value_at(x, y);
            const double v = c.vignetting_at(16.0, test::rho_of_pixel(c, x, y));
            shortest_alone += std::max(frames.back().cfa_dn[i] - 512.0, 0.0) / (e_shortest * v);
            ++px;
        }
    }
    ASSERT_GT(px, 700);
    // The per-pixel error is ~6% (the 1/128 s frame's 256 DN), so the patch's mean is good to ~0.3%.
    EXPECT_NEAR(sum / (moment * px), 1.0, 0.02);
    // What the shortest frame's clamped readings alone give (the rule this replaces): far off.
    EXPECT_GT(shortest_alone / (moment * px), 1.2);
    // The other moment was dropped on the sun's moment's own readings, and the value is those
    // readings: one moment, measured.
    ASSERT_TRUE(m.sun_region_moment_disagreement.has_value());
    EXPECT_LT(*m.sun_region_moment_disagreement, 1e-3);
    // The same rule in the double reference, in both frame orders, and the kernels bit for bit.
    for (const bool reversed : {false, true}) {
        SCOPED_TRACE(reversed ? "shortest frame first" : "shortest frame last");
        const std::vector<RawFrame> stack = reversed ? std::vector<RawFrame>(frames.rbegin(), frames.rend()) : frames;
        const MergedMosaic s = test::merge_all(c, stack, options);
        test::expect_matches_reference_and_kernels_agree(c, stack, options, s);
    }
}

// Two longer frames that disagree (a cloud edge crossing between 1/32 s f/4 and 1/16 s f/16, 4x apart)
// while every shorter frame reads below its floor: the survivor (the shorter of the two) is
// consistent with the shortest frame's 4 DN, and so was the dropped moment; which one the sun's moment
// had cannot be measured, and the change lies (capped at what the shortest frame could not exclude)
// three quarters of the patch's value away.
TEST(MergeSunMoment, LongerFramesThatDisagreeBelowAnUnderexposedShortestFrameAreAMomentDisagreement) {
    const auto c = test::synthetic_calibration(128, 128, 2.0, 8.0);
    const double early = 2e6, late = 8e6;  // 3906 DN at 1/32 s f/4; 1953 DN at 1/16 s f/16, 3.8 at 1/8192 s
    auto in_patch = [](int x, int y) { return std::hypot(x + 0.5 - 64.0, y + 0.5 - 64.0) <= 16.0; };
    Field before(128 * 128, 1e5), after(128 * 128, 1e5);
    for (int y = 0; y < 128; ++y) {
        for (int x = 0; x < 128; ++x) {
            if (!in_patch(x, y)) continue;
            before[index_of(c, x, y)] = early;
            after[index_of(c, x, y)] = late;
        }
    }
    const std::vector<RawFrame> frames = two_moment_bracket(c, before, after, 3, 31);
    const MergeOptions options = sun_region_options();
    const MergedMosaic m = test::merge_all(c, frames, options);
    ASSERT_TRUE(m.sun_region_moment_disagreement.has_value());
    EXPECT_NEAR(*m.sun_region_moment_disagreement, 0.75, 0.05);
    if (merge_avx2_available()) {
        MergeOptions scalar = options, avx2 = options;
        scalar.kernel = MergeKernel::scalar;
        avx2.kernel = MergeKernel::avx2;
        EXPECT_EQ(test::merge_all(c, frames, scalar).sun_region_moment_disagreement,
                  test::merge_all(c, frames, avx2).sun_region_moment_disagreement);
    }
}

// fast_clouds' patch standing still: the longer frames' samples agree with the shortest frame's readings,
// nothing is dropped, and the region is one moment although almost none of it rests on the shortest
// frame's valid samples (the flag's former criterion, a share below one half, called that mixed).
TEST(MergeSunMoment, AStillRegionHasNoMomentDisagreementHoweverLittleTheShortestFrameHolds) {
    const auto c = test::synthetic_calibration(128, 128, 2.0, 8.0);
    const double radiance = 4.0 * 2097152.0;
    Field field(128 * 128, 1e5);
    for (int y = 0; y < 128; ++y) {
        for (int x = 0; x < 128; ++x) {
            if (std::hypot(x + 0.5 - 64.0, y + 0.5 - 64.0) <= 16.0) field[index_of(c, x, y)] = radiance;
        }
    }
    std::mt19937_64 rng(29);
    std::vector<RawFrame> frames;
    UtcTime t{};
    for (const auto& s : test::seven_frame_bracket()) {
        frames.push_back(test::render_frame(c, field, s, &rng, 512, 16383, t));
        t += std::chrono::seconds(7);
    }
    const MergeOptions options = sun_region_options();
    const MergedMosaic m = test::merge_all(c, frames, options);
    ASSERT_TRUE(m.sun_region_shortest_share.has_value());
    EXPECT_LT(*m.sun_region_shortest_share, 0.5);
    ASSERT_TRUE(m.sun_region_moment_disagreement.has_value());
    EXPECT_LT(*m.sun_region_moment_disagreement, 1e-3);
    MergeOptions no_motion = options;
    no_motion.motion_rejection = false;
    EXPECT_FALSE(test::merge_all(c, frames, no_motion).sun_region_moment_disagreement.has_value());
}

}  // namespace
}  // namespace skyprobe
