// `skyprobe capture` and `skyprobe merge` run as subprocesses (the built binary), on small
// simulated frames: the files and the JSON they produce, and their errors on bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;

struct Result {
    int exit_code = -1;
    std::string out;
    std::string err;
};

std::string quote(const std::string& s) { return "'" + s + "'"; }

Result skyprobe(const std::string& args, const fs::path& scratch) {
    const fs::path binary = fs::path(SKYPROBE_BINARY_DIR) / "daemon" / "skyprobe";
    const fs::path err_file = scratch / "stderr.txt";
    const std::string cmd = quote(binary.string()) + " " + args + " 2>" + quote(err_file.string());
    Result r;
    FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) return r;
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, pipe)) r.out.append(buf, n);
    const int status = pclose(pipe);
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::ifstream e(err_file);
    std::stringstream ss;
    ss << e.rdbuf();
    r.err = ss.str();
    return r;
}

class CliTest : public ::testing::Test {
protected:
    void SetUp() override {
        std::random_device rd;
        dir_ = fs::temp_directory_path() / ("skyprobe-cli-" + std::to_string(rd()));
        fs::create_directories(dir_);
        ASSERT_TRUE(fs::exists(fs::path(SKYPROBE_BINARY_DIR) / "daemon" / "skyprobe")) << "build the skyprobe target";
    }
    void TearDown() override { fs::remove_all(dir_); }

    static std::string scene(int width = 600, int height = 400, const char* time = "2026-06-21T19:50:00Z") {
        return std::string("--lat 34.02 --lon -118.29 --time ") + time + " --width " + std::to_string(width) +
               " --height " + std::to_string(height) + " --noise-free";
    }
    Result simulate(const std::string& name, const std::string& aperture, const std::string& shutter,
                    int width = 600) {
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
    const Result r =
        skyprobe("capture --camera sim " + scene() + " --strategy paper --tolerance-pixels 0 --out " + quote(out.string()),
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
    for (const char* key : {"f_number", "shutter_s", "iso", "start", "end", "saturated_sky_fraction",
                            "underexposed_sky_fraction", "reason"}) {
        EXPECT_TRUE(f0.contains(key)) << key;
    }
    EXPECT_EQ(f0.at("reason"), "meter");
    EXPECT_TRUE(j.at("flags").is_array());
    EXPECT_GT(j.at("capture_seconds").get<double>(), 0.0);
    for (const char* stage : {"analysis", "merge", "demosaic", "write"}) EXPECT_TRUE(j.at("cpu_ms").contains(stage));
    EXPECT_GT(j.at("cpu_ms").at("write").get<double>(), 0.0);

    const ProbeMetadata m = read_probe_metadata(out / "probe.exr");
    EXPECT_EQ(m.strategy, "paper");
    EXPECT_EQ(m.frames.size(), j.at("frames").size());
    ASSERT_TRUE(m.planning.has_value());

    // The next probe plans from this one's file.
    const fs::path out2 = dir_ / "probe2";
    const Result r2 = skyprobe("capture --camera sim --lat 34.02 --lon -118.29 --time 2026-06-21T19:51:00Z "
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
    r = skyprobe("capture --camera gphoto2 " + scene() + " --strategy paper --out " + quote(out.string()), dir_);
    EXPECT_EQ(r.exit_code, 2);
}

TEST_F(CliTest, MergeCombinesRawFilesReadingTheirExposureTags) {
    ASSERT_EQ(simulate("a", "4", "1/30").exit_code, 0);
    ASSERT_EQ(simulate("b", "16", "1/125").exit_code, 0);
    ASSERT_EQ(simulate("c", "16", "1/8000").exit_code, 0);
    const fs::path out = dir_ / "merged.exr";
    const Result r = skyprobe("merge " + quote((dir_ / "a" / "frame.dng").string()) + " " +
                                  quote((dir_ / "b" / "frame.dng").string()) + " " +
                                  quote((dir_ / "c" / "frame.dng").string()) + " --calibration " +
                                  quote((dir_ / "a" / "calibration.json").string()) + " --lat 34.02 --lon -118.29" +
                                  " --out " + quote(out.string()),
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

    // No files, or a missing calibration.
    EXPECT_EQ(skyprobe("merge" + cal + to, dir_).exit_code, 2);
    r = skyprobe("merge " + a + " --calibration " + quote((dir_ / "none.json").string()) + to, dir_);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("none.json"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
    // No temporary files either.
    for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos);
}

}  // namespace
}  // namespace skyprobe
