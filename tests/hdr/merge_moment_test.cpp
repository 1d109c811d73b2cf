// When the merged values were measured: the moments the merge reports for the sky and the sun's
// region (MergedMosaic::sky_time, sun_region_time), and how much of each part its reference frame
// measured (sky_reference_frame_share, sun_region_reference_frame_share).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>

#include "hdr/synthetic.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe {
namespace {

using test::Field;

double seconds_between(UtcTime a, UtcTime b) { return duration_to_seconds(b - a); }

UtcTime middle_of(const RawFrame& f) { return f.exposure_start + (f.exposure_end - f.exposure_start) / 2; }

// Frames of one static field at `settings`, the k-th starting at k * gap_s.
std::vector<RawFrame> timed_frames(const Calibration& c, const Field& field,
                                   const std::vector<ExposureSettings>& settings, double gap_s, std::mt19937_64* rng) {
    std::vector<RawFrame> frames;
    for (std::size_t k = 0; k < settings.size(); ++k) {
        const UtcTime start = UtcTime{} + seconds_to_duration(gap_s * static_cast<double>(k));
        frames.push_back(test::render_frame(c, field, settings[k], rng, 512, 16383, start));
    }
    return frames;
}

// Both frames valid everywhere: the sky's moment is the frames' middles weighted by the signal each
// contributed, 8:1 as their exposures (and as the estimate's shot-noise weights). The first frame
// measured every pixel.
TEST(MergeMoment, AValidSkyShowsItsFramesMiddlesWeightedByTheSignalEachContributed) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    const Field field(64 * 64, 2e9);  // f/16: ~7630 DN at 1/1024 s, ~954 DN at 1/8192 s
    const auto frames = timed_frames(c, field, {{16.0, 1.0 / 1024.0, 100}, {16.0, 1.0 / 8192.0, 100}}, 10.0, nullptr);
    const MergedMosaic m = test::merge_all(c, frames);
    ASSERT_TRUE(m.sky_time.has_value());
    const double expected_s =
        (8.0 * 0.0 + 1.0 * seconds_between(middle_of(frames[0]), middle_of(frames[1]))) / 9.0;  // from the first
    EXPECT_NEAR(seconds_between(middle_of(frames[0]), *m.sky_time), expected_s, 1e-4);
    ASSERT_TRUE(m.sky_reference_frame_share.has_value());
    EXPECT_DOUBLE_EQ(*m.sky_reference_frame_share, 1.0);
    EXPECT_FALSE(m.sun_region_time.has_value());  // no region
    test::expect_matches_reference_and_kernels_agree(c, frames, {}, m);
}

// A bracket from short to long over a dim sky: the first frame reads below its floor everywhere,
// so the sky rests on the last two frames alone, and shows their moment (their middles weighted 1:4
// by their signal), 20-30 s after the first frame. The first frame measured none of it.
TEST(MergeMoment, ASkyTheFirstFrameCouldNotMeasureShowsTheFramesThatDid) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    const Field field(64 * 64, 2e5);  // f/4: 26 DN at 1/512 s, 1563 DN at 1/8 s, 6250 DN at 1/2 s
    std::mt19937_64 rng(5);
    const auto frames =
        timed_frames(c, field, {{4.0, 1.0 / 512.0, 100}, {4.0, 1.0 / 8.0, 100}, {4.0, 1.0 / 2.0, 100}}, 10.0, &rng);
    const MergedMosaic m = test::merge_all(c, frames);
    ASSERT_TRUE(m.sky_time.has_value());
    const double t1 = seconds_between(middle_of(frames[0]), middle_of(frames[1]));
    const double t2 = seconds_between(middle_of(frames[0]), middle_of(frames[2]));
    EXPECT_NEAR(seconds_between(middle_of(frames[0]), *m.sky_time), (t1 + 4.0 * t2) / 5.0, 1e-3);
    ASSERT_TRUE(m.sky_reference_frame_share.has_value());
    EXPECT_EQ(*m.sky_reference_frame_share, 0.0);
    test::expect_matches_reference_and_kernels_agree(c, frames, {}, m);
}

// Underexposed in every frame: the value is the longest frame's estimate, and its moment that
// frame's middle, whichever frame came first.
TEST(MergeMoment, ASkyUnderexposedEverywhereShowsTheLongestFramesMoment) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    const Field field(64 * 64, 2e3);  // f/4 1/2 s: 63 DN, below the floor
    std::mt19937_64 rng(9);
    for (const bool longest_first : {false, true}) {
        SCOPED_TRACE(longest_first ? "longest first" : "longest last");
        std::vector<ExposureSettings> settings{{4.0, 1.0 / 64.0, 100}, {4.0, 1.0 / 8.0, 100}, {4.0, 1.0 / 2.0, 100}};
        if (longest_first) std::reverse(settings.begin(), settings.end());
        const auto frames = timed_frames(c, field, settings, 10.0, &rng);
        const MergedMosaic m = test::merge_all(c, frames);
        ASSERT_EQ(m.valid_pixels, 0u);
        ASSERT_TRUE(m.sky_time.has_value());
        const RawFrame& longest = longest_first ? frames.front() : frames.back();
        EXPECT_NEAR(seconds_between(middle_of(longest), *m.sky_time), 0.0, 1e-6);
        ASSERT_TRUE(m.sky_reference_frame_share.has_value());
        EXPECT_EQ(*m.sky_reference_frame_share, longest_first ? 1.0 : 0.0);
    }
}

// The sun's region. Where the shortest frame reads a valid sample it holds the region and the
// region shows its moment (here the only valid frame there); where every frame reads below its
// floor, the value is the shortest frame's moment's combined readings, held by it and shown at its
// middle; where the shortest frame reads below its floor and longer frames are valid (an overcast
// seen by a bracket from short to long), the region rests on those frames and shows their moment.
TEST(MergeMoment, TheSunsRegionShowsTheMomentOfTheFramesItsValueRestsOn) {
    const auto c = test::synthetic_calibration(96, 96, 2.0, 8.0);
    MergeOptions options;
    options.sun_region = SunRegion{48.0, 48.0, 12.0};
    const std::vector<ExposureSettings> bracket{
        {16.0, 1.0 / 8192.0, 100}, {4.0, 1.0 / 64.0, 100}, {4.0, 1.0 / 4.0, 100}};
    struct Case {
        const char* name;
        double radiance;  // the whole field, static
        double share;     // of the region held by the shortest frame
    };
    // disc: 7153 DN at f/16 1/8192 s, the longer frames saturate. dark: 78 DN at f/4 1/4 s, every
    // frame below its floor. overcast: 0.5 DN at 1/8192 s, 977 DN at f/4 1/64 s (valid), 1/4 s saturates.
    for (const Case& k : {Case{"disc", 1.5e10, 1.0}, Case{"dark", 5e3, 1.0}, Case{"overcast", 1e6, 0.0}}) {
        SCOPED_TRACE(k.name);
        const Field field(96 * 96, k.radiance);
        std::mt19937_64 rng(17);
        const auto frames = timed_frames(c, field, bracket, 20.0, &rng);
        const MergedMosaic m = test::merge_all(c, frames, options);
        ASSERT_TRUE(m.sun_region_time.has_value());
        ASSERT_TRUE(m.sun_region_reference_frame_share.has_value());
        EXPECT_NEAR(*m.sun_region_reference_frame_share, k.share, 1e-9);
        const double shown_s = seconds_between(middle_of(frames[0]), *m.sun_region_time);
        const double expected_s = k.share == 1.0 ? 0.0 : seconds_between(middle_of(frames[0]), middle_of(frames[1]));
        EXPECT_NEAR(shown_s, expected_s, 1e-3);
        test::expect_matches_reference_and_kernels_agree(c, frames, options, m);
    }
}

// Hat weights: the sky's moment and its first frame's share are counted as for inverse-variance
// weights (the frames' signal and samples); the first frame measured every pixel.
TEST(MergeMoment, HatWeightsGiveTheSkysMomentAndShare) {
    const auto c = test::synthetic_calibration(64, 64, 2.0, 8.0);
    const Field field(64 * 64, 2e9);
    const auto frames = timed_frames(c, field, {{16.0, 1.0 / 1024.0, 100}, {16.0, 1.0 / 8192.0, 100}}, 10.0, nullptr);
    MergeOptions hat;
    hat.weighting = MergeWeighting::hat;
    const MergedMosaic m = test::merge_all(c, frames, hat);
    ASSERT_TRUE(m.sky_time.has_value());
    const double t1 = seconds_between(middle_of(frames[0]), middle_of(frames[1]));
    const double shown_s = seconds_between(middle_of(frames[0]), *m.sky_time);
    EXPECT_GT(shown_s, 0.0);
    EXPECT_LT(shown_s, t1);
    EXPECT_NEAR(shown_s, t1 / 9.0, 1e-3);  // the signal: 8:1
    ASSERT_TRUE(m.sky_reference_frame_share.has_value());
    EXPECT_DOUBLE_EQ(*m.sky_reference_frame_share, 1.0);
    EXPECT_FALSE(m.sun_region_reference_frame_share.has_value());
}

}  // namespace
}  // namespace skyprobe
