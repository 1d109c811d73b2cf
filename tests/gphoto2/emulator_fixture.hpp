// Shared set-up for the tests that drive real libgphoto2 against the PTP/IP emulator.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "skyprobe/capture/ptpip_emulator.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/gphoto2_camera.hpp"

namespace skyprobe::test {

// libgphoto2 keeps its settings (the PTP/IP GUID) under $HOME: every test process gets a fresh
// temporary one so tests never touch the user's.
inline const std::filesystem::path& temporary_home() {
    static const std::filesystem::path home = [] {
        std::string pattern = (std::filesystem::temp_directory_path() / "skyprobe-gphoto2-home-XXXXXX").string();
        if (!::mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed for " + pattern);
        ::setenv("HOME", pattern.c_str(), 1);
        return std::filesystem::path(pattern);
    }();
    return home;
}

// A site on the equator (the sun well up all year) where it is `local_solar_hours` now: a real
// camera runs in real time, so a test that needs daylight picks the longitude that has it.
inline Site site_at_local_solar_time(UtcTime now, double local_solar_hours) {
    const auto since_midnight = now - std::chrono::floor<std::chrono::days>(now);
    double longitude_deg = (local_solar_hours - duration_to_seconds(since_midnight) / 3600.0) * 15.0;
    while (longitude_deg > 180.0) longitude_deg -= 360.0;
    while (longitude_deg <= -180.0) longitude_deg += 360.0;
    return Site{0.5, longitude_deg, 10.0};
}

// One libgphoto2 context per test process, as in the daemon.
inline Gphoto2Context& shared_gphoto2_context() {
    temporary_home();
    static Gphoto2Context context;
    return context;
}

inline emulator::EmulatorOptions fast_emulator_options() {
    emulator::EmulatorOptions o;
    o.real_seconds_per_exposure_second = 0.0;  // no waiting for the shutter in unit tests
    o.stall_s = 3.0;                     // just past libgphoto2's 2.5 s PTP/IP read timeout
    return o;
}

class EmulatorTest : public ::testing::Test {
protected:
    void SetUp() override { start_emulator(fast_emulator_options()); }
    void TearDown() override {
        if (emulator_) emulator_->stop();
    }

    void start_emulator(emulator::EmulatorOptions options, emulator::TestPattern pattern = {}) {
        temporary_home();
        if (emulator_) emulator_->stop();
        pattern_ = pattern;
        emulator_ = std::make_unique<emulator::PtpIpEmulator>(options, emulator::test_pattern_source(pattern));
        emulator_->start();
    }

    Gphoto2Options backend_options() const {
        Gphoto2Options o;
        o.port = emulator_->gphoto2_port();
        o.transfer_budget_s = 2.0;
        o.frame_width_px = pattern_.width_px;  // no test frame at open: the counts below stay exact
        o.frame_height_px = pattern_.height_px;
        return o;
    }

    std::unique_ptr<Gphoto2Camera> open_backend() {
        return std::make_unique<Gphoto2Camera>(shared_gphoto2_context(), backend_options(), *clock_);
    }

    std::unique_ptr<Clock> clock_ = make_system_clock();
    std::unique_ptr<emulator::PtpIpEmulator> emulator_;
    emulator::TestPattern pattern_;
};

}  // namespace skyprobe::test
