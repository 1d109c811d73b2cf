// The USB reset rung without a USB camera: the gphoto2 connector's reset goes through the
// UsbResetter seam, here a scripted stand-in, so each libusb outcome's handling is exercised.
// What libusb itself does on real hardware is not tested here (see docs/real-rig.md).
#include <gtest/gtest.h>

#include "emulator_fixture.hpp"
#include "skyprobe/capture/recovery.hpp"

namespace skyprobe::test {
namespace {

class ScriptedUsb final : public UsbResetter {
public:
    explicit ScriptedUsb(Outcome outcome) : outcome_(std::move(outcome)) {}
    Outcome reset(unsigned bus, unsigned address) override {
        calls.emplace_back(bus, address);
        return outcome_;
    }
    std::vector<std::pair<unsigned, unsigned>> calls;

private:
    Outcome outcome_;
};

struct ResetCase {
    UsbResetter::Outcome outcome;
    bool throws;
    const char* message_part;  // in the error, when it throws
};

class UsbResetRung : public ::testing::TestWithParam<ResetCase> {};

TEST_P(UsbResetRung, TheConnectorResetsTheConfiguredBusAndAddress) {
    auto clock = make_system_clock();
    Gphoto2Options options;
    options.port = "usb:001,007";
    auto usb = std::make_shared<ScriptedUsb>(GetParam().outcome);
    auto connector = make_gphoto2_connector(shared_gphoto2_context(), options, *clock, usb);
    if (GetParam().throws) {
        try {
            connector->reset_device();
            FAIL() << "the reset did not fail";
        } catch (const CameraError& e) {
            EXPECT_EQ(e.kind(), CameraError::Kind::disconnected);  // the ladder goes on to autodetect
            EXPECT_NE(std::string(e.what()).find(GetParam().message_part), std::string::npos) << e.what();
            EXPECT_NE(std::string(e.what()).find("usb:001,007"), std::string::npos) << e.what();
        }
    } else {
        EXPECT_NO_THROW(connector->reset_device());
    }
    ASSERT_EQ(usb->calls.size(), 1u);
    EXPECT_EQ(usb->calls.front(), std::make_pair(1u, 7u));
}

using R = UsbResetter::Result;
INSTANTIATE_TEST_SUITE_P(
    Outcomes, UsbResetRung,
    ::testing::Values(ResetCase{{R::reset, ""}, false, ""}, ResetCase{{R::re_enumerated, "LIBUSB_ERROR_NOT_FOUND"}, false, ""},
                      ResetCase{{R::not_found, ""}, true, "no USB device"},
                      ResetCase{{R::no_access, "LIBUSB_ERROR_ACCESS"}, true, "udev rule"},
                      ResetCase{{R::failed, "LIBUSB_ERROR_IO"}, true, "LIBUSB_ERROR_IO"}));

TEST(UsbReset, NetworkAndMalformedPortsHaveNothingToReset) {
    ScriptedUsb usb({R::reset, ""});
    for (const char* port : {"ptpip:127.0.0.1:15740", "usb:1", "usb:001,007x", "auto"}) {
        try {
            reset_usb_device(port, usb);
            FAIL() << port;
        } catch (const CameraError& e) {
            EXPECT_EQ(e.kind(), CameraError::Kind::unsupported) << port;
        }
    }
    EXPECT_TRUE(usb.calls.empty());
}

TEST(UsbReset, ThePtpIpConnectorSaysTheRungDoesNotApply) {
    auto clock = make_system_clock();
    Gphoto2Options options;
    options.port = "ptpip:127.0.0.1:15740:15740";
    auto usb = std::make_shared<ScriptedUsb>(UsbResetter::Outcome{R::reset, ""});
    auto connector = make_gphoto2_connector(shared_gphoto2_context(), options, *clock, usb);
    try {
        connector->reset_device();
        FAIL();
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::unsupported);
    }
    EXPECT_TRUE(usb->calls.empty());
}

TEST(UsbReset, RealLibusbReportsAnAbsentDeviceAsDisconnected) {
    // Bus 255 address 255 does not exist: libusb (or a missing USB bus) says so; nothing is reset.
    const auto usb = make_libusb_resetter();
    try {
        reset_usb_device("usb:255,255", *usb);
        FAIL() << "reset a device that does not exist";
    } catch (const CameraError& e) {
        EXPECT_EQ(e.kind(), CameraError::Kind::disconnected) << e.what();
    }
}

}  // namespace
}  // namespace skyprobe::test
