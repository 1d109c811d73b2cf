// `skyprobe capture` and `skyprobe merge` run as subprocesses (the built binary), on small
// simulated frames: the files and the JSON they produce, and their errors on bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/ptpip_emulator.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/base/exr_rgb.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "cli/run_skyprobe.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;

constexpr std::uint16_t kExifExposureTime = 0x829A;
constexpr std::uint16_t kExifFNumber = 0x829D;

// Makes a TIFF/DNG lack one EXIF tag without rewriting the file: the entry in the EXIF directory
// is renumbered to the (unassigned) tag just below it, which keeps the directory sorted and
// every reader skips. Returns false when the file has no such entry.
bool drop_exif_tag(const fs::path& file, std::uint16_t tag) {
    std::vector<unsigned char> b;
    {
        std::ifstream in(file, std::ios::binary);
        b.assign(std::istreambuf_iterator<char>(in), {});
    }
    if (b.size() < 8) return false;
    const bool little = b[0] == 'I';
    auto u16 = [&](std::size_t at) -> std::uint32_t {
        return little ? b[at] | b[at + 1] << 8 : b[at] << 8 | b[at + 1];
    };
    auto u32 = [&](std::size_t at) -> std::uint32_t {
        return little ? u16(at) | u16(at + 2) << 16 : u16(at) << 16 | u16(at + 2);
    };
    auto find_entry = [&](std::size_t ifd, std::uint32_t wanted) -> std::size_t {
        if (ifd + 2 > b.size()) return 0;
        const std::uint32_t n = u16(ifd);
        for (std::uint32_t i = 0; i < n && ifd + 2 + 12 * (i + 1) <= b.size(); ++i) {
            const std::size_t e = ifd + 2 + 12 * i;
            if (u16(e) == wanted) return e;
        }
        return 0;
    };
    const std::size_t exif_pointer = find_entry(u32(4), 0x8769);  // ExifIFD in IFD0
    if (exif_pointer == 0) return false;
    const std::size_t entry = find_entry(u32(exif_pointer + 8), tag);
    if (entry == 0) return false;
    const std::uint16_t renamed = static_cast<std::uint16_t>(tag - 1);
    b[entry] = static_cast<unsigned char>(little ? renamed & 0xff : renamed >> 8);
    b[entry + 1] = static_cast<unsigned char>(little ? renamed >> 8 : renamed & 0xff);
    std::ofstream(file, std::ios::binary | std::ios::trunc)
        .write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
    return true;
}

class CliTest : public ::testing::Test {
protected:
    void SetUp() override {
        std::random_device rd;
        dir_ = fs::temp_directory_path() / ("skyprobe-cli-" + std::to_string(rd()));
        fs::create_directories(dir_);
        ASSERT_TRUE(fs::exists(fs::path(SKYPROBE_BINARY_DIR) / "bin" / "skyprobe")) << "build the skyprobe target";
    }
    void TearDown() override { fs::remove_all(dir_); }

    static std::string scene(int width = 600, int height = 400, const char* time = "2026-06-21T19:50:00Z") {
        return std::string("--lat 34.02 --lon -118.29 --time ") + time + " --width " + std::to_string(width) +
               " --height " + std::to_string(height) + " --noise-free";
    }
    Result simulate(const std::string& name, const std::string& aperture, const std::string& shutter, int width = 600) {
        // `simulate` takes no --noise-free: drop it.
        std::string opts = scene(width);
        opts.erase(opts.find(" --noise-free"));
        return skyprobe("simulate " + opts + " --aperture " + aperture + " --shutter " + shutter + " --out " +
                            quote((dir_ / name).string()),
                        dir_);
    }
    fs::path dir_;
};

TEST_F(CliTest, CaptureWritesTheProbeTruthAndCalibrationAndPrintsOneJsonObject) {
    const fs::path out = dir_ / "probe1";
    const Result r = skyprobe(
        "capture --camera sim " + scene() + " --strategy paper --tolerance-pixels 0 --out " + quote(out.string()),
        dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(fs::exists(out / "probe.exr"));
    EXPECT_TRUE(fs::exists(out / "truth.exr"));
    EXPECT_TRUE(fs::exists(out / "calibration.json"));
    const auto j = nlohmann::json::parse(r.out);  // exactly one object: parse would fail on trailing text
    ASSERT_TRUE(j.is_object());
    ASSERT_TRUE(j.at("frames").is_array());
    ASSERT_GE(j.at("frames").size(), 2u);
    const auto& f0 = j.at("frames")[0];
    for (const char* key : {"f_number", "shutter_s", "iso", "exposure_start", "exposure_end",
                            "saturated_sky_fraction",
                            "underexposed_sky_fraction", "reason"}) {
        EXPECT_TRUE(f0.contains(key)) << key;
    }
    EXPECT_EQ(f0.at("reason"), "meter");
    EXPECT_TRUE(j.at("flags").is_array());
    EXPECT_GT(j.at("capture_s").get<double>(), 0.0);
    for (const char* stage : {"analysis", "merge", "demosaic", "write"}) EXPECT_TRUE(j.at("cpu_ms").contains(stage));
    EXPECT_GT(j.at("cpu_ms").at("write").get<double>(), 0.0);

    const ProbeMetadata m = read_probe_metadata(out / "probe.exr");
    EXPECT_EQ(m.strategy, "paper");
    EXPECT_EQ(m.frames.size(), j.at("frames").size());
    // The probe's two moments, as its header says (the sun's region at the sun's).
    EXPECT_EQ(j.at("sky_reference_time"), format_iso8601_utc(m.sky_reference_time));
    EXPECT_EQ(j.at("sun_reference_time"), format_iso8601_utc(m.sun_reference_time));
    EXPECT_LE(j.at("sky_reference_time").get<std::string>(), j.at("sun_reference_time").get<std::string>());
    ASSERT_TRUE(m.planning.has_value());

    // The next probe plans from this one's file.
    const fs::path out2 = dir_ / "probe2";
    const Result r2 = skyprobe(
        "capture --camera sim --lat 34.02 --lon -118.29 --time 2026-06-21T19:51:00Z "
        "--width 600 --height 400 --noise-free --strategy predictive --tolerance-pixels 0 "
        "--previous " +
            quote((out / "probe.exr").string()) + " --out " + quote(out2.string()),
        dir_);
    ASSERT_EQ(r2.exit_code, 0) << r2.err;
    const auto j2 = nlohmann::json::parse(r2.out);
    for (const auto& flag : j2.at("flags")) EXPECT_NE(flag, "fell_back_to_paper");
    EXPECT_NE(j2.at("frames")[0].at("reason"), "meter");
    EXPECT_TRUE(fs::exists(out2 / "probe.exr"));
}

TEST_F(CliTest, CaptureRejectsBadOptionsAndWritesNothing) {
    const fs::path out = dir_ / "bad";
    Result r = skyprobe("capture --camera sim " + scene() + " --strategy bogus --out " + quote(out.string()), dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("fixed, paper, predictive"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
    r = skyprobe("capture --camera sim " + scene() + " --strategy predictive --previous " +
                     quote((dir_ / "missing.exr").string()) + " --out " + quote(out.string()),
                 dir_);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("missing.exr"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out / "probe.exr"));
    r = skyprobe("capture --camera canon " + scene() + " --strategy paper --out " + quote(out.string()), dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("sim, gphoto2"), std::string::npos) << r.err;
    // A real camera takes no simulated scene, and needs a port, a calibration and the site.
    r = skyprobe("capture --camera gphoto2 " + scene() + " --port auto --strategy paper --out " + quote(out.string()),
                 dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("--camera sim only"), std::string::npos) << r.err;
    r = skyprobe("capture --camera gphoto2 --lat 34 --lon -118 --calibration x.json --strategy paper --out " +
                     quote(out.string()),
                 dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("--port"), std::string::npos) << r.err;
    r = skyprobe(
        "capture --camera gphoto2 --port serial:/dev/ttyS0 --lat 34 --lon -118 --calibration x.json "
        "--strategy paper --out " +
            quote(out.string()),
        dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("ptpip:"), std::string::npos) << r.err;
    r = skyprobe("capture --camera sim " + scene() + " --port auto --strategy paper --out " + quote(out.string()),
                 dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("--camera gphoto2"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
}

// The real-camera path end to end: libgphoto2 in the CLI process talks PTP/IP to the emulator in
// this one, which renders the simulator's sky at the settings asked for.
class CliGphoto2Test : public CliTest {
protected:
    void SetUp() override {
        CliTest::SetUp();
        scene_.site = {34.02, -118.29, 70.0};
        clock_ = make_accelerated_clock(parse_iso8601("2026-06-21T19:50:00Z"), 1.0);
        simulator_ = std::make_unique<SimulatedCamera>(scene_, SimRigConfig::with_size(360, 240), *clock_);
        emulator::EmulatorOptions options;
        options.real_seconds_per_exposure_second = 0.0;  // no waiting for the shutter
        emulator_ =
            std::make_unique<emulator::PtpIpEmulator>(options, emulator::simulator_source(*simulator_, *clock_));
        emulator_->start();
        save_calibration(simulator_->true_calibration(), dir_ / "rig.json");
        // libgphoto2 keeps settings under $HOME: the CLI gets a fresh one.
        fs::create_directories(dir_ / "home");
        env_ = "HOME=" + quote((dir_ / "home").string());
    }
    void TearDown() override {
        emulator_->stop();
        CliTest::TearDown();
    }
    Result capture(const std::string& port, const fs::path& calibration, const fs::path& out,
                   const std::string& strategy = "paper") {
        return skyprobe("capture --camera gphoto2 --port " + port + " --calibration " + quote(calibration.string()) +
                            " --lat 34.02 --lon -118.29 --elevation 70 --strategy " + strategy + " --out " +
                            quote(out.string()),
                        dir_, env_);
    }

    SceneConfig scene_;
    std::unique_ptr<Clock> clock_;
    std::unique_ptr<SimulatedCamera> simulator_;
    std::unique_ptr<emulator::PtpIpEmulator> emulator_;
    std::string env_;
};

TEST_F(CliGphoto2Test, CapturesAProbeFromAPtpIpCamera) {
    const fs::path out = dir_ / "real";
    const Result r = capture(emulator_->gphoto2_port(), dir_ / "rig.json", out);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    ASSERT_GE(j.at("frames").size(), 2u);  // the strategy decides how many
    EXPECT_EQ(j.at("frames")[0].at("reason"), "meter");
    EXPECT_GT(j.at("capture_s").get<double>(), 0.0);
    // The backend's dark frame at open (to learn the frame size), then the probe's.
    EXPECT_EQ(emulator_->stats().captures, static_cast<int>(j.at("frames").size()) + 1);
    EXPECT_EQ(emulator_->stats().objects_on_card, 0);
    // No truth for a real camera: the probe alone.
    EXPECT_TRUE(fs::exists(out / "probe.exr"));
    EXPECT_FALSE(fs::exists(out / "truth.exr"));
    EXPECT_FALSE(fs::exists(out / "calibration.json"));
    EXPECT_EQ(j.at("files").size(), 1u);
    const ProbeMetadata m = read_probe_metadata(out / "probe.exr");
    EXPECT_EQ(m.camera.backend, "gphoto2");
    EXPECT_FALSE(m.simulated());
    EXPECT_EQ(m.strategy, "paper");
    EXPECT_EQ(m.calibration_id, simulator_->true_calibration().id);
    ASSERT_TRUE(m.planning.has_value());

    // The next probe plans from this one.
    const fs::path out2 = dir_ / "real2";
    const Result r2 = skyprobe("capture --camera gphoto2 --port " + emulator_->gphoto2_port() + " --calibration " +
                                   quote((dir_ / "rig.json").string()) +
                                   " --lat 34.02 --lon -118.29 --strategy predictive --previous " +
                                   quote((out / "probe.exr").string()) + " --out " + quote(out2.string()),
                               dir_, env_);
    ASSERT_EQ(r2.exit_code, 0) << r2.err;
    const auto j2 = nlohmann::json::parse(r2.out);
    for (const auto& flag : j2.at("flags")) EXPECT_NE(flag, "fell_back_to_paper");
    EXPECT_NE(j2.at("frames")[0].at("reason"), "meter");
}

TEST_F(CliGphoto2Test, ACalibrationForAnotherFrameSizeIsRefusedAndNothingIsWritten) {
    SimulatedCamera other(scene_, SimRigConfig::with_size(600, 400), *clock_);
    save_calibration(other.true_calibration(), dir_ / "other.json");
    const fs::path out = dir_ / "mismatch";
    const Result r = capture(emulator_->gphoto2_port(), dir_ / "other.json", out);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("600x400"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("360x240"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out / "probe.exr"));
}

TEST_F(CliGphoto2Test, NoCameraAtThePortFailsNamingItAndWritesNothing) {
    // A port nobody listens on any more: an emulator that has stopped.
    emulator::PtpIpEmulator gone(emulator::EmulatorOptions{}, emulator::simulator_source(*simulator_, *clock_));
    gone.start();
    const std::string port = gone.gphoto2_port();
    gone.stop();
    const fs::path out = dir_ / "none";
    const Result r = capture(port, dir_ / "rig.json", out);
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find(port), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out / "probe.exr"));
    // And a missing calibration file is the caller's error, named.
    const Result c = capture(emulator_->gphoto2_port(), dir_ / "absent.json", out);
    EXPECT_EQ(c.exit_code, 2) << c.err;
    EXPECT_NE(c.err.find("absent.json"), std::string::npos) << c.err;
    EXPECT_FALSE(fs::exists(out / "probe.exr"));
}

TEST_F(CliTest, MergeCombinesRawFilesReadingTheirExposureTags) {
    ASSERT_EQ(simulate("a", "4", "1/30").exit_code, 0);
    ASSERT_EQ(simulate("b", "16", "1/125").exit_code, 0);
    ASSERT_EQ(simulate("c", "16", "1/8000").exit_code, 0);
    const fs::path out = dir_ / "merged.exr";
    const Result r =
        skyprobe("merge " + quote((dir_ / "a" / "frame.dng").string()) + " " +
                     quote((dir_ / "b" / "frame.dng").string()) + " " + quote((dir_ / "c" / "frame.dng").string()) +
                     " --calibration " + quote((dir_ / "a" / "calibration.json").string()) +
                     " --lat 34.02 --lon -118.29" + " --out " + quote(out.string()),
                 dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    ASSERT_EQ(j.at("frames").size(), 3u);
    EXPECT_DOUBLE_EQ(j.at("frames")[0].at("f_number").get<double>(), 4.0);
    EXPECT_NEAR(j.at("frames")[0].at("shutter_s").get<double>(), 1.0 / 30, 1e-9);
    EXPECT_NEAR(j.at("frames")[2].at("shutter_s").get<double>(), 1.0 / 8000, 1e-12);
    const Probe p = read_probe_exr(out);
    EXPECT_EQ(p.width_px, 300);
    EXPECT_EQ(p.metadata.strategy, "merge");
    EXPECT_EQ(p.metadata.frames.size(), 3u);
}

TEST_F(CliTest, MergeBadInputNamesTheFileAndLeavesNothingBehind) {
    ASSERT_EQ(simulate("a", "4", "1/30").exit_code, 0);
    ASSERT_EQ(simulate("wide", "16", "1/125", 640).exit_code, 0);
    const fs::path out = dir_ / "merged.exr";
    const std::string a = quote((dir_ / "a" / "frame.dng").string());
    const std::string cal = " --calibration " + quote((dir_ / "a" / "calibration.json").string());
    const std::string to = " --out " + quote(out.string());

    // Unreadable: not a raw at all.
    const fs::path junk = dir_ / "junk.dng";
    std::ofstream(junk) << "not a raw file";
    Result r = skyprobe("merge " + a + " " + quote(junk.string()) + cal + to, dir_);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("junk.dng"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));

    // Missing file.
    r = skyprobe("merge " + a + " " + quote((dir_ / "nope.dng").string()) + cal + to, dir_);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("nope.dng"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));

    // Mixed sizes.
    const std::string wide = quote((dir_ / "wide" / "frame.dng").string());
    r = skyprobe("merge " + a + " " + wide + cal + to, dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("wide/frame.dng"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("mixed-size"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));

    // A calibration for another frame size.
    r = skyprobe("merge " + a + " --calibration " + quote((dir_ / "wide" / "calibration.json").string()) + to, dir_);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("calibration"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("a/frame.dng"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));

    // Missing exposure tags: the frame's exposure cannot be known, so it cannot be merged.
    for (const std::uint16_t tag : {kExifExposureTime, kExifFNumber}) {
        SCOPED_TRACE("EXIF tag " + std::to_string(tag));
        const fs::path untagged = dir_ / ("untagged-" + std::to_string(tag) + ".dng");
        fs::copy_file(dir_ / "a" / "frame.dng", untagged, fs::copy_options::overwrite_existing);
        ASSERT_TRUE(drop_exif_tag(untagged, tag));
        r = skyprobe("merge " + a + " " + quote(untagged.string()) + cal + to, dir_);
        EXPECT_EQ(r.exit_code, 2);
        EXPECT_NE(r.err.find(untagged.filename().string()), std::string::npos) << r.err;
        EXPECT_NE(r.err.find("missing exposure tags"), std::string::npos) << r.err;
        EXPECT_FALSE(fs::exists(out));
    }

    // No files, or a missing calibration.
    EXPECT_EQ(skyprobe("merge" + cal + to, dir_).exit_code, 2);
    r = skyprobe("merge " + a + " --calibration " + quote((dir_ / "none.json").string()) + to, dir_);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("none.json"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
    // No temporary files either.
    for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos);
}

// `skyprobe products` and `skyprobe export` on a captured probe.
TEST_F(CliTest, ProductsPrintsTheProbesProductsAndExportWritesTheMapAndTheSunLight) {
    const fs::path out = dir_ / "probe";
    ASSERT_EQ(skyprobe("capture --camera sim " + scene() + " --strategy paper --tolerance-pixels 0 --out " +
                           quote(out.string()),
                       dir_)
                  .exit_code,
              0);
    const std::string probe = quote((out / "probe.exr").string());
    const Result p = skyprobe("products " + probe + " --calibration " + quote((out / "calibration.json").string()), dir_);
    ASSERT_EQ(p.exit_code, 0) << p.err;
    const auto j = nlohmann::json::parse(p.out);
    EXPECT_GT(j.at("products").at("illuminance").at("ghi_lx").at("value").get<double>(), 1000.0);
    EXPECT_TRUE(j.at("products").at("sun").at("visible").at("value").get<bool>());
    EXPECT_TRUE(j.at("gendaylit").at("command").get<std::string>().starts_with("gendaylit -ang "));
    // Without the calibration the probe's own fisheye gives the same GHI.
    const auto own = nlohmann::json::parse(skyprobe("products " + probe, dir_).out);
    EXPECT_NEAR(own.at("products").at("illuminance").at("ghi_lx").at("value").get<double>(),
                j.at("products").at("illuminance").at("ghi_lx").at("value").get<double>(), 1e-6);

    const fs::path map = dir_ / "map.exr", sun = dir_ / "sun.json";
    const Result e = skyprobe("export " + probe + " --latlong " + quote(map.string()) +
                                  " --width 256 --sun remove --sun-json " + quote(sun.string()),
                              dir_);
    ASSERT_EQ(e.exit_code, 0) << e.err;
    const ExrRgbImage image = read_exr_rgb(map);
    EXPECT_EQ(image.width_px, 256);
    EXPECT_EQ(image.height_px, 128);
    std::ifstream in(sun);
    const auto light = nlohmann::json::parse(in);
    EXPECT_GT(light.at("illuminance_lx").get<double>(), 1000.0);
    EXPECT_EQ(light.at("direction").size(), 3u);

    // Bad options name themselves and write nothing.
    const fs::path none = dir_ / "none.exr";
    Result bad = skyprobe("export " + probe + " --latlong " + quote(none.string()) + " --width 255", dir_);
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("--width"), std::string::npos) << bad.err;
    bad = skyprobe("export " + probe + " --latlong " + quote(none.string()) + " --sun drop", dir_);
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("--sun"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(none));
    bad = skyprobe("products " + quote((dir_ / "missing.exr").string()), dir_);
    EXPECT_NE(bad.exit_code, 0);
    EXPECT_NE(bad.err.find("missing.exr"), std::string::npos) << bad.err;
}

}  // namespace
}  // namespace skyprobe
