// Which moment a probe says each part shows (set_reference_times, pipeline.hpp): the reference
// frame's middle while that frame measured most of the part, the merge's measured moment when it
// measured little, and with no disc to see the sky's moment for the sun's cone too.
#include <gtest/gtest.h>

#include <chrono>
#include <stdexcept>

#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe {
namespace {

UtcTime at_s(double s) { return UtcTime{} + seconds_to_duration(s); }

FrameRecord frame(double f_number, double shutter_s, double start_s) {
    FrameRecord f;
    f.settings = {f_number, shutter_s, 100};
    f.exposure_start = at_s(start_s);
    f.exposure_end = at_s(start_s + shutter_s);
    return f;
}

// A bracket from short to long, 10 s apart: the shortest frame first.
ProbeMetadata short_to_long() {
    ProbeMetadata m;
    m.frames = {frame(16.0, 1.0 / 8000.0, 0.0), frame(4.0, 1.0 / 60.0, 10.0), frame(4.0, 1.0, 20.0)};
    return m;
}

MergedMosaic measured(double sky_share, double sun_share) {
    MergedMosaic mosaic;
    mosaic.sky_time = at_s(18.0);
    mosaic.sky_reference_frame_share = sky_share;
    mosaic.sun_region_time = at_s(12.0);
    mosaic.sun_region_reference_frame_share = sun_share;
    return mosaic;
}

TEST(ReferenceTimes, APartItsReferenceFrameMeasuredShowsThatFramesMiddle) {
    ProbeMetadata m = short_to_long();
    set_reference_times(m, measured(0.9, 0.5), true);
    EXPECT_EQ(m.sky_reference_time, frame_middle(m.frames.front()));
    EXPECT_EQ(m.sun_reference_time, frame_middle(m.frames.front()));  // the shortest frame
}

TEST(ReferenceTimes, APartItsReferenceFrameMeasuredLittleShowsTheMeasuredMoment) {
    ProbeMetadata m = short_to_long();
    set_reference_times(m, measured(0.1, 0.49), true);
    EXPECT_EQ(m.sky_reference_time, at_s(18.0));
    EXPECT_EQ(m.sun_reference_time, at_s(12.0));
}

TEST(ReferenceTimes, TheSunsReferenceIsTheShortestFrameWhereverItComesInTheBracket) {
    ProbeMetadata m;
    m.frames = {frame(4.0, 1.0 / 60.0, 0.0), frame(4.0, 1.0, 10.0), frame(16.0, 1.0 / 8000.0, 20.0)};
    set_reference_times(m, measured(0.9, 0.9), true);
    EXPECT_EQ(m.sky_reference_time, frame_middle(m.frames[0]));
    EXPECT_EQ(m.sun_reference_time, frame_middle(m.frames[2]));
    EXPECT_EQ(shortest_frame_middle(m.frames), frame_middle(m.frames[2]));
}

TEST(ReferenceTimes, WithoutMeasuredMomentsTheReferenceFramesStandIn) {
    ProbeMetadata m = short_to_long();
    set_reference_times(m, MergedMosaic{}, true);
    EXPECT_EQ(m.sky_reference_time, frame_middle(m.frames.front()));
    EXPECT_EQ(m.sun_reference_time, frame_middle(m.frames.front()));
}

TEST(ReferenceTimes, WithTheSunOutOfViewTheSunsConeIsSky) {
    ProbeMetadata m = short_to_long();
    set_reference_times(m, measured(0.1, 0.9), false);
    EXPECT_EQ(m.sky_reference_time, at_s(18.0));
    EXPECT_EQ(m.sun_reference_time, m.sky_reference_time);
}

TEST(ReferenceTimes, NoFramesIsAnError) {
    ProbeMetadata m;
    EXPECT_THROW(set_reference_times(m, MergedMosaic{}, true), std::invalid_argument);
    EXPECT_THROW(shortest_frame_middle({}), std::invalid_argument);
}

}  // namespace
}  // namespace skyprobe
