// Whole probes through real libgphoto2: the emulator renders the simulator's sky at the settings
// the strategy chose, the backend downloads and decodes them, the pipeline merges them.
#include <gtest/gtest.h>

#include <algorithm>

#include "emulator_fixture.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe::test {
namespace {

class ProbeThroughGphoto2 : public ::testing::Test {
protected:
    void SetUp() override {
        temporary_home();
        scene_.site = {34.02, -118.29, 70.0};
        // Local noon in Los Angeles: the sun high, the clock running at real speed.
        clock_ = make_accelerated_clock(parse_iso8601("2026-06-21T19:50:00Z"), 1.0);
        simulator_ = std::make_unique<SimulatedCamera>(scene_, SimRigConfig::with_size(360, 240), *clock_);
        emulator_ = std::make_unique<emulator::PtpIpEmulator>(fast_emulator_options(),
                                                              emulator::simulator_source(*simulator_, *clock_));
        emulator_->start();
        Gphoto2Options o;
        o.port = emulator_->gphoto2_port();
        camera_ = std::make_unique<Gphoto2Camera>(shared_gphoto2_context(), o, *clock_);
    }

    PipelineOptions options(const std::string& strategy) const {
        PipelineOptions o;
        o.strategy = strategy;
        o.site = scene_.site;
        return o;
    }

    void expect_frames_from_the_camera(const PipelineResult& r) const {
        const CameraCapabilities caps = emulator_->capabilities();
        for (const auto& f : r.probe.metadata.frames) {
            EXPECT_TRUE(std::any_of(caps.shutter_speeds_s.begin(), caps.shutter_speeds_s.end(),
                                    [&](double s) { return std::abs(s - f.settings.shutter_s) < 1e-9; }))
                << f.settings.shutter_s;
        }
        EXPECT_EQ(r.probe.metadata.camera.backend, "gphoto2");
        EXPECT_FALSE(r.probe.metadata.simulated());
        EXPECT_EQ(emulator_->stats().objects_on_card, 0);
        EXPECT_GT(r.probe.width_px, 0);
        const bool any_valid = std::any_of(r.probe.validity.begin(), r.probe.validity.end(),
                                           [](std::uint8_t v) { return v == std::uint8_t(Validity::valid); });
        EXPECT_TRUE(any_valid);
    }

    SceneConfig scene_;
    std::unique_ptr<Clock> clock_;
    std::unique_ptr<SimulatedCamera> simulator_;
    std::unique_ptr<emulator::PtpIpEmulator> emulator_;
    std::unique_ptr<Gphoto2Camera> camera_;
};

TEST_F(ProbeThroughGphoto2, PaperThenPredictiveProbesAreCapturedAndMerged) {
    const Calibration calibration = simulator_->true_calibration();
    const PipelineResult paper = capture_probe(*camera_, calibration, options("paper"), *clock_);
    EXPECT_GE(paper.probe.metadata.frames.size(), 2u);  // the strategy decides how many
    // The backend's dark test frame at open (to learn the frame size) plus the probe's frames.
    EXPECT_EQ(static_cast<int>(paper.probe.metadata.frames.size()) + 1, emulator_->stats().captures);
    EXPECT_EQ(camera_->capabilities().width_px, 360);
    expect_frames_from_the_camera(paper);
    ASSERT_TRUE(paper.summary.valid());

    auto predictive_options = options("predictive");
    predictive_options.previous = paper.summary;
    const int captures_before = emulator_->stats().captures;
    const PipelineResult predictive = capture_probe(*camera_, calibration, predictive_options, *clock_);
    EXPECT_GE(predictive.probe.metadata.frames.size(), 1u);
    EXPECT_EQ(emulator_->stats().captures - captures_before,
              static_cast<int>(predictive.probe.metadata.frames.size()));
    expect_frames_from_the_camera(predictive);
    EXPECT_EQ(predictive.probe.metadata.strategy, "predictive");
}

TEST_F(ProbeThroughGphoto2, ACameraFailureAbandonsTheProbe) {
    emulator_->inject(emulator::Fault::drop_mid_transfer, -1);
    EXPECT_THROW(capture_probe(*camera_, simulator_->true_calibration(), options("paper"), *clock_), CameraError);
}

}  // namespace
}  // namespace skyprobe::test
