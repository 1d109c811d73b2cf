// The libgphoto2 backend through the real libgphoto2 ptp2 driver against the PTP/IP emulator.
#include <gtest/gtest.h>

#include <gphoto2/gphoto2-port-result.h>
#include <gphoto2/gphoto2-result.h>

#include <atomic>
#include <cmath>

#include "emulator_fixture.hpp"

namespace skyprobe::test {
namespace {

using emulator::Fault;

// The test pattern's DN at column x for the given settings (see emulator::TestPattern).
double expected_dn(const emulator::TestPattern& p, int x, const ExposureSettings& s) {
    const double t = static_cast<double>(x) / (p.width_px - 1);
    const double radiance = p.low_dn_per_exposure * std::pow(p.high_dn_per_exposure / p.low_dn_per_exposure, t);
    return std::min<double>(p.white_level_dn, std::round(p.black_level_dn + radiance * exposure_factor(s)));
}

double mean_above_black(const RawFrame& f) {
    double sum = 0.0;
    for (const auto v : f.cfa_dn) sum += std::max(0, int(v) - f.black_level_dn);
    return sum / static_cast<double>(f.cfa_dn.size());
}

TEST(Gphoto2Parse, ChoicesParseWithoutTheLocale) {
    EXPECT_DOUBLE_EQ(*parse_shutter_choice("1/8000"), 1.0 / 8000);
    EXPECT_DOUBLE_EQ(*parse_shutter_choice("0.0100s"), 0.01);
    EXPECT_DOUBLE_EQ(*parse_shutter_choice("0,0100s"), 0.01);  // libgphoto2 under a German locale
    EXPECT_DOUBLE_EQ(*parse_shutter_choice("30"), 30.0);
    EXPECT_DOUBLE_EQ(*parse_shutter_choice("2.5"), 2.5);
    EXPECT_FALSE(parse_shutter_choice("bulb"));
    EXPECT_FALSE(parse_shutter_choice("1/0"));
    EXPECT_DOUBLE_EQ(*parse_aperture_choice("f/5.6"), 5.6);
    EXPECT_DOUBLE_EQ(*parse_aperture_choice("F11"), 11.0);
    EXPECT_DOUBLE_EQ(*parse_aperture_choice("4"), 4.0);
    EXPECT_FALSE(parse_aperture_choice("implicit auto"));
    EXPECT_EQ(*parse_iso_choice("400"), 400);
    EXPECT_EQ(*parse_iso_choice("ISO 1600"), 1600);
    EXPECT_FALSE(parse_iso_choice("Auto"));
}

TEST(Gphoto2Errors, CodesMapToRecoveryKinds) {
    EXPECT_EQ(gphoto2_error_kind(GP_ERROR_CAMERA_BUSY), CameraError::Kind::busy);
    EXPECT_EQ(gphoto2_error_kind(GP_ERROR_TIMEOUT), CameraError::Kind::timeout);
    EXPECT_EQ(gphoto2_error_kind(GP_ERROR_IO), CameraError::Kind::disconnected);
    EXPECT_EQ(gphoto2_error_kind(GP_ERROR_IO_USB_CLAIM), CameraError::Kind::disconnected);
    EXPECT_EQ(gphoto2_error_kind(GP_ERROR_NOT_SUPPORTED), CameraError::Kind::unsupported);
    EXPECT_EQ(gphoto2_error_kind(GP_ERROR_CORRUPTED_DATA), CameraError::Kind::decode);
}

TEST(Gphoto2Ports, UnknownPortSchemesAreRefusedByName) {
    auto clock = make_system_clock();
    Gphoto2Options o;
    o.port = "serial:/dev/ttyS0";
    try {
        Gphoto2Camera camera(shared_gphoto2_context(), o, *clock);
        FAIL() << "opened a serial port";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::unsupported);
        EXPECT_NE(std::string(e.what()).find("serial:/dev/ttyS0"), std::string::npos);
    }
}

TEST(Gphoto2Ports, AManualClockIsRefused) {
    ManualClock clock(UtcTime{});
    Gphoto2Options o;
    o.port = "ptpip:127.0.0.1:1:1";
    EXPECT_THROW(Gphoto2Camera(shared_gphoto2_context(), o, clock), std::invalid_argument);
}

TEST_F(EmulatorTest, CapabilitiesComeFromTheCamerasWidgets) {
    auto camera = open_backend();
    const CameraCapabilities caps = camera->capabilities();
    const CameraCapabilities truth = emulator_->capabilities();
    ASSERT_EQ(caps.shutter_speeds_s.size(), truth.shutter_speeds_s.size());
    for (std::size_t i = 0; i < caps.shutter_speeds_s.size(); ++i)
        EXPECT_NEAR(caps.shutter_speeds_s[i], truth.shutter_speeds_s[i], 1e-9) << i;
    ASSERT_EQ(caps.f_numbers.size(), truth.f_numbers.size());
    for (std::size_t i = 0; i < caps.f_numbers.size(); ++i) EXPECT_NEAR(caps.f_numbers[i], truth.f_numbers[i], 1e-9);
    EXPECT_EQ(caps.isos, truth.isos);
    EXPECT_TRUE(caps.aperture_priority);
    EXPECT_EQ(camera->family(), Gphoto2Family::generic_ptp);
    const CameraIdentity id = camera->identity();
    EXPECT_EQ(id.backend, "gphoto2");
    EXPECT_EQ(id.make, "Skyprobe Emulator");
    EXPECT_FALSE(id.simulated);
}

TEST_F(EmulatorTest, SettingsAreAppliedVerifiedAndTheFrameDecoded) {
    auto camera = open_backend();
    const RawFrame frame = camera->capture({5.6, 0.01, 400});
    EXPECT_NEAR(frame.settings.f_number, 5.6, 1e-6);
    EXPECT_NEAR(frame.settings.shutter_s, 0.01, 1e-9);
    EXPECT_EQ(frame.settings.iso, 400);
    const ExposureSettings on_camera = emulator_->current_settings();
    EXPECT_NEAR(on_camera.f_number, 5.6, 1e-6);
    EXPECT_NEAR(on_camera.shutter_s, 0.01, 1e-9);
    EXPECT_EQ(on_camera.iso, 400);

    const emulator::TestPattern pattern;
    ASSERT_EQ(frame.width_px, pattern.width_px);
    ASSERT_EQ(frame.height_px, pattern.height_px);
    EXPECT_EQ(frame.black_level_dn, pattern.black_level_dn);
    for (const int x : {0, pattern.width_px / 2, pattern.width_px - 1})
        EXPECT_EQ(frame.at(x, 3), expected_dn(pattern, x, frame.settings)) << "column " << x;
    EXPECT_EQ(camera->capabilities().width_px, pattern.width_px);

    // Downloaded and deleted: nothing is left on the card.
    const auto stats = emulator_->stats();
    EXPECT_EQ(stats.captures, 1);
    EXPECT_EQ(stats.downloads, 1);
    EXPECT_EQ(stats.objects_on_card, 0);
    EXPECT_LT(frame.exposure_start, frame.exposure_end);
}

TEST_F(EmulatorTest, ConsecutiveFramesFollowTheRequestedSettings) {
    auto camera = open_backend();
    const auto caps = camera->capabilities();
    const double shutters[] = {caps.shutter_speeds_s.front(), 0.002, 0.5};
    for (const double s : shutters) {
        const RawFrame f = camera->capture({16.0, s, 100});
        EXPECT_NEAR(f.settings.shutter_s, s, 1e-9);
        EXPECT_NEAR(f.settings.f_number, 16.0, 1e-6);
    }
    EXPECT_EQ(emulator_->stats().captures, 3);
}

TEST_F(EmulatorTest, ValuesTheCameraDoesNotListAreUnsupported) {
    auto camera = open_backend();
    try {
        camera->capture({5.0001, 0.01, 100});
        FAIL() << "accepted f/5.0001";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::unsupported);
        EXPECT_NE(std::string(e.what()).find("f/5.6"), std::string::npos) << e.what();
    }
    EXPECT_THROW(camera->capture({5.6, 0.0123, 100}), CameraError);
    EXPECT_THROW(camera->capture({5.6, 0.01, 123}), CameraError);
    EXPECT_EQ(emulator_->stats().captures, 0);
}

TEST_F(EmulatorTest, AperturePriorityLetsTheCameraMeter) {
    auto camera = open_backend();
    const RawFrame frame = camera->capture({8.0, std::nullopt, 100});
    EXPECT_FALSE(camera->last_capture_metered_in_software());
    EXPECT_NEAR(frame.settings.f_number, 8.0, 1e-6);
    // The emulator aims the mean at 18 % of the range; its shutter list is ~1/3 stop apart.
    const double fraction = mean_above_black(frame) / (frame.white_level_dn - frame.black_level_dn);
    EXPECT_GT(fraction, 0.18 / 1.6);
    EXPECT_LT(fraction, 0.18 * 1.6);
}

// A sky whose brightness the test switches: the emulator renders one of two test patterns.
class SwitchableSky {
public:
    SwitchableSky(emulator::TestPattern dim, emulator::TestPattern bright)
        : dim_(emulator::test_pattern_source(dim)), bright_(emulator::test_pattern_source(bright)) {}
    emulator::FrameSource source() {
        return [this](const ExposureSettings& s) { return brighter_ ? bright_(s) : dim_(s); };
    }
    void brighten() { brighter_ = true; }

private:
    emulator::FrameSource dim_;
    emulator::FrameSource bright_;
    std::atomic<bool> brighter_{false};
};

emulator::TestPattern dim_sky() {
    emulator::TestPattern p;
    p.low_dn_per_exposure = 20.0;  // at f/8 the camera's meter wants its longest shutter (30 s)
    p.high_dn_per_exposure = 200.0;
    return p;
}

emulator::TestPattern bright_sky() {
    emulator::TestPattern p;
    p.low_dn_per_exposure = 2.0e5;  // at f/8, 0.5 s is far over the metering target
    p.high_dn_per_exposure = 2.0e7;
    return p;
}

TEST_F(EmulatorTest, AvHonoursTheLongestShutterAndMetersAgainWhenTheSkyBrightens) {
    SwitchableSky sky(dim_sky(), bright_sky());
    emulator_->stop();
    emulator_ = std::make_unique<emulator::PtpIpEmulator>(fast_emulator_options(), sky.source());
    emulator_->start();
    auto camera = open_backend();
    const CaptureRequest capped{8.0, std::nullopt, 100, 0.5};

    RawFrame f = camera->capture(capped);
    EXPECT_NEAR(f.settings.shutter_s, 0.5, 1e-9);
    EXPECT_TRUE(camera->last_capture_capped());
    EXPECT_EQ(emulator_->stats().captures, 2);  // the camera's Av frame (30 s), then the manual one at the cap

    // Still dim: straight to the manual frame at the cap, no long exposure.
    f = camera->capture(capped);
    EXPECT_NEAR(f.settings.shutter_s, 0.5, 1e-9);
    EXPECT_TRUE(camera->last_capture_capped());
    EXPECT_EQ(emulator_->stats().captures, 3);

    // A cap between listed speeds: the longest listed one within it (0.5 s; 0.6 s is listed too).
    f = camera->capture({8.0, std::nullopt, 100, 0.55});
    EXPECT_NEAR(f.settings.shutter_s, 0.5, 1e-9);
    EXPECT_EQ(emulator_->stats().captures, 4);

    // Brighter: the frame at the cap is over the metering target, so the camera meters again.
    sky.brighten();
    f = camera->capture(capped);
    EXPECT_FALSE(camera->last_capture_capped());
    EXPECT_LT(f.settings.shutter_s, 0.5);
    EXPECT_EQ(emulator_->stats().captures, 6);  // the frame at the cap, then the Av frame
    f = camera->capture(capped);
    EXPECT_FALSE(camera->last_capture_capped());
    EXPECT_LT(f.settings.shutter_s, 0.5);
    EXPECT_EQ(emulator_->stats().captures, 7);  // Av at once

    // Without a cap the camera's choice stands, however long.
    const RawFrame uncapped = camera->capture({8.0, std::nullopt, 100});
    EXPECT_FALSE(camera->last_capture_capped());
    EXPECT_EQ(emulator_->stats().objects_on_card, 0);
    EXPECT_GT(uncapped.settings.shutter_s, 0.0);
}

TEST_F(EmulatorTest, SoftwareMeteringNeverGoesBeyondTheLongestShutter) {
    auto options = fast_emulator_options();
    options.aperture_priority = false;
    start_emulator(options, dim_sky());
    auto camera = open_backend();
    const RawFrame f = camera->capture({8.0, std::nullopt, 100, 0.5});
    EXPECT_TRUE(camera->last_capture_metered_in_software());
    EXPECT_NEAR(f.settings.shutter_s, 0.5, 1e-9);  // the dim sky wants more; the cap holds
    EXPECT_LE(emulator_->stats().last_settings.shutter_s, 0.5 + 1e-9);
}

TEST_F(EmulatorTest, UnchangedSettingsAreNotRewrittenButADriftedCameraIsCaught) {
    auto camera = open_backend();
    camera->capture({5.6, 0.01, 400});
    EXPECT_GE(camera->last_frame_timing().widgets_written, 3);
    camera->capture({5.6, 0.01, 400});
    EXPECT_EQ(camera->last_frame_timing().widgets_written, 0);
    EXPECT_GE(camera->last_frame_timing().widgets_unchanged, 3);
    camera->capture({5.6, 0.02, 400});
    EXPECT_EQ(camera->last_frame_timing().widgets_written, 1);  // the shutter alone

    // Someone turns the ISO dial on the camera: the next frame comes back at ISO 100, the backend
    // rewrites every widget and takes the frame again.
    const int captures = emulator_->stats().captures;
    emulator_->turn_dials({5.6, 0.02, 100});
    const RawFrame f = camera->capture({5.6, 0.02, 400});
    EXPECT_EQ(f.settings.iso, 400);
    EXPECT_EQ(emulator_->stats().captures, captures + 2);
    EXPECT_GE(camera->last_frame_timing().widgets_written, 3);
}

TEST_F(EmulatorTest, WithoutAvTheBackendMetersInSoftware) {
    auto options = fast_emulator_options();
    options.aperture_priority = false;
    start_emulator(options);
    auto camera = open_backend();
    EXPECT_FALSE(camera->capabilities().aperture_priority);
    const RawFrame frame = camera->capture({8.0, std::nullopt, 100});
    EXPECT_TRUE(camera->last_capture_metered_in_software());
    const double fraction = mean_above_black(frame) / (frame.white_level_dn - frame.black_level_dn);
    EXPECT_GT(fraction, 0.18 / 1.6);
    EXPECT_LT(fraction, 0.18 * 1.6);
    EXPECT_GE(emulator_->stats().captures, 2);  // at least one test frame
}

TEST_F(EmulatorTest, ARefusedSettingIsSettingRejected) {
    auto camera = open_backend();
    // libgphoto2 retries a refused property itself, so the camera refuses persistently here.
    emulator_->inject(Fault::refuse_property, -1);
    try {
        camera->capture({5.6, 0.01, 100});
        FAIL() << "a refused setting went unnoticed";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::setting_rejected) << e.what();
    }
    EXPECT_EQ(emulator_->stats().captures, 0);
    emulator_->clear_faults();
    EXPECT_NO_THROW(camera->capture({5.6, 0.01, 100}));
}

TEST_F(EmulatorTest, AnIgnoredSettingIsCaughtInTheExif) {
    auto camera = open_backend();
    emulator_->inject(Fault::ignore_property, -1);  // every SetDevicePropValue is acknowledged and ignored
    try {
        camera->capture({5.6, 0.25, 1600});
        FAIL() << "an ignored setting went unnoticed";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::setting_rejected) << e.what();
        EXPECT_NE(std::string(e.what()).find("EXIF"), std::string::npos) << e.what();
    }
    emulator_->clear_faults();
    EXPECT_NEAR(camera->capture({5.6, 0.25, 1600}).settings.shutter_s, 0.25, 1e-9);
}

TEST_F(EmulatorTest, ABusyCameraIsReportedBusy) {
    auto camera = open_backend();
    emulator_->inject(Fault::device_busy, 1);
    try {
        camera->capture({5.6, 0.01, 100});
        FAIL() << "busy went unnoticed";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::busy) << e.what();
    }
    EXPECT_NO_THROW(camera->capture({5.6, 0.01, 100}));
}

TEST_F(EmulatorTest, AMissingCaptureCompleteEndsAtTheBackendsDeadline) {
    auto camera = open_backend();
    emulator_->inject(Fault::no_capture_complete, 1);
    try {
        camera->capture({5.6, 0.01, 100});
        FAIL() << "waited forever or returned without CaptureComplete";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::timeout) << e.what();
    }
    // The stray object was deleted and the connection still works.
    EXPECT_EQ(emulator_->stats().objects_on_card, 0);
    EXPECT_NO_THROW(camera->capture({5.6, 0.01, 100}));
}

TEST_F(EmulatorTest, ADroppedTransferIsADisconnection) {
    auto camera = open_backend();
    emulator_->inject(Fault::drop_mid_transfer, 1);
    try {
        camera->capture({5.6, 0.01, 100});
        FAIL() << "a dropped transfer went unnoticed";
    } catch (const CameraError& e) {
        EXPECT_TRUE(e.kind() == CameraError::Kind::disconnected || e.kind() == CameraError::Kind::protocol)
            << to_string(e.kind()) << ": " << e.what();
    }
}

TEST_F(EmulatorTest, NothingListeningIsDisconnected) {
    Gphoto2Options o = backend_options();
    emulator_->stop();
    try {
        Gphoto2Camera camera(shared_gphoto2_context(), o, *clock_);
        FAIL() << "opened a camera that is not there";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::disconnected) << e.what();
        EXPECT_NE(std::string(e.what()).find(o.port), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace skyprobe::test
