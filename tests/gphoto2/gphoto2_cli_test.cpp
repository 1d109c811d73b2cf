// Stock `gphoto2` against the emulator: anyone can try the libgphoto2 path without a camera.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "emulator_fixture.hpp"
#include "skyprobe/capture/raw_io.hpp"

namespace skyprobe::test {
namespace {

std::filesystem::path find_gphoto2() {
    for (const char* dir : {"/usr/bin", "/usr/local/bin", "/bin"}) {
        const std::filesystem::path p = std::filesystem::path(dir) / "gphoto2";
        if (std::filesystem::exists(p)) return p;
    }
    return {};
}

class Gphoto2Cli : public EmulatorTest {
protected:
    void SetUp() override {
        binary_ = find_gphoto2();
        if (binary_.empty()) GTEST_SKIP() << "the gphoto2 command-line tool is not installed (apt install gphoto2)";
        EmulatorTest::SetUp();
        work_ = temporary_home() / ("cli-" + std::to_string(emulator_->port()));
        std::filesystem::create_directories(work_);
    }

    // Runs gphoto2 on the emulator; returns its exit status and fills `out` with stdout+stderr.
    int run(const std::string& arguments, std::string& out) {
        const auto log = work_ / "out.txt";
        const std::string command = "cd '" + work_.string() + "' && LANG=C LC_ALL=C timeout 60 '" + binary_.string() +
                                    "' --port " + emulator_->gphoto2_port() + " --camera 'PTP/IP Camera' " +
                                    arguments + " > '" + log.string() + "' 2>&1";
        const int status = std::system(command.c_str());
        std::ifstream in(log);
        std::stringstream ss;
        ss << in.rdbuf();
        out = ss.str();
        return status;
    }

    std::filesystem::path binary_;
    std::filesystem::path work_;
};

TEST_F(Gphoto2Cli, SummaryNamesTheEmulator) {
    std::string out;
    ASSERT_EQ(run("--summary", out), 0) << out;
    EXPECT_NE(out.find("Manufacturer: Skyprobe Emulator"), std::string::npos) << out;
    EXPECT_NE(out.find("F-Number(0x5007)"), std::string::npos) << out;
    EXPECT_NE(out.find("Exposure Time(0x500d)"), std::string::npos) << out;
}

TEST_F(Gphoto2Cli, ListsGetsAndSetsConfig) {
    std::string out;
    ASSERT_EQ(run("--list-config", out), 0) << out;
    for (const char* widget : {"/f-number", "/shutterspeed", "/iso", "/expprogram", "/exposuremetermode"})
        EXPECT_NE(out.find(widget), std::string::npos) << widget << " missing from\n" << out;
    ASSERT_EQ(run("--get-config f-number", out), 0) << out;
    EXPECT_NE(out.find("Choice: 0 f/2.8"), std::string::npos) << out;
    ASSERT_EQ(run("--set-config f-number=f/11 --set-config shutterspeed=0.0020s --set-config iso=800", out), 0)
        << out;
    const ExposureSettings s = emulator_->current_settings();
    EXPECT_NEAR(s.f_number, 11.0, 1e-9);
    EXPECT_NEAR(s.shutter_s, 0.002, 1e-12);
    EXPECT_EQ(s.iso, 800);
}

TEST_F(Gphoto2Cli, CapturesAndDownloadsADng) {
    std::string out;
    ASSERT_EQ(run("--set-config f-number=f/4 --set-config iso=200", out), 0) << out;
    ASSERT_EQ(run("--capture-image-and-download --filename frame.dng", out), 0) << out;
    const RawFrame frame = read_raw(work_ / "frame.dng");
    EXPECT_NEAR(frame.settings.f_number, 4.0, 1e-6);
    EXPECT_EQ(frame.settings.iso, 200);
    EXPECT_EQ(frame.width_px, emulator::TestPattern{}.width_px);
    EXPECT_EQ(emulator_->stats().objects_on_card, 0) << "gphoto2 deletes after download";
}

}  // namespace
}  // namespace skyprobe::test
