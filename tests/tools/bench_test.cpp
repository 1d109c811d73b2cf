// `skyprobe bench --quick` end to end, as CI runs it: the real binary in a subprocess, its files
// read back and parsed, and the qualitative properties the bench exists to show. No timing asserts.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

const fs::path kBinary = fs::path(SKYPROBE_BINARY_DIR) / "daemon" / "skyprobe";

struct CliRun {
    int exit_code = -1;
    std::string output;
};

CliRun run_skyprobe(const std::string& args, const fs::path& log) {
    const std::string cmd = kBinary.string() + " " + args + " > " + log.string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    CliRun r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::ifstream in(log);
    r.output.assign(std::istreambuf_iterator<char>(in), {});
    return r;
}

std::vector<std::vector<std::string>> read_csv(const fs::path& path) {
    std::ifstream in(path);
    std::vector<std::vector<std::string>> rows;
    std::string line;
    while (std::getline(in, line)) {
        std::vector<std::string> cells;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, ',')) cells.push_back(cell);
        if (!line.empty() && line.back() == ',') cells.emplace_back();
        rows.push_back(cells);
    }
    return rows;
}

class BenchQuick : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        dir_ = new fs::path(fs::temp_directory_path() / ("skyprobe-bench-test-" + std::to_string(::getpid())));
        fs::remove_all(*dir_);
        fs::create_directories(*dir_);
        run_ = new CliRun(run_skyprobe("bench --quick --out " + dir_->string(), *dir_ / "stdout.txt"));
    }
    static void TearDownTestSuite() {
        fs::remove_all(*dir_);
        delete dir_;
        delete run_;
    }
    static nlohmann::json report() {
        std::ifstream in(*dir_ / "bench.json");
        return nlohmann::json::parse(in);
    }
    static fs::path* dir_;
    static CliRun* run_;
};
fs::path* BenchQuick::dir_ = nullptr;
CliRun* BenchQuick::run_ = nullptr;

TEST_F(BenchQuick, ExitsZeroAndPrintsTheTable) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    EXPECT_NE(run_->output.find("| scene | strategy | merge | frames |"), std::string::npos) << run_->output;
}

TEST_F(BenchQuick, JsonRowsHaveFiniteMetrics) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    const auto j = report();
    ASSERT_TRUE(j.contains("rows"));
    ASSERT_GE(j["rows"].size(), 8u);
    for (const auto& row : j["rows"]) {
        SCOPED_TRACE(row.dump());
        EXPECT_GE(row["frames"].get<int>(), 1);
        for (const char* key : {"sky_rel_rms", "sky_rel_p99", "ghi_err", "no_sample_fraction", "capture_seconds",
                                "peak_memory_mib"}) {
            ASSERT_TRUE(row[key].is_number()) << key;
            EXPECT_TRUE(std::isfinite(row[key].get<double>())) << key;
            EXPECT_GE(row[key].get<double>(), 0.0) << key;
        }
        // Defined whenever the sun is above the horizon; null (never NaN) otherwise.
        EXPECT_TRUE(row["sun_energy_err"].is_null() ||
                    (row["sun_energy_err"].is_number() && std::isfinite(row["sun_energy_err"].get<double>())));
        for (const char* stage : {"analysis", "merge", "demosaic", "write", "total"}) {
            EXPECT_TRUE(std::isfinite(row["cpu_ms"][stage].get<double>())) << stage;
        }
        EXPECT_GT(row["scored_pixels"].get<long long>(), 0);
    }
    EXPECT_TRUE(j["machine"]["cpu_model"].is_string());
    EXPECT_TRUE(j["build"]["compiler"].is_string());
}

TEST_F(BenchQuick, CsvMatchesJson) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    const auto rows = read_csv(*dir_ / "bench.csv");
    const auto j = report();
    ASSERT_EQ(rows.size(), j["rows"].size() + 1);  // header + rows
    const auto& header = rows.front();
    for (std::size_t r = 1; r < rows.size(); ++r) {
        ASSERT_EQ(rows[r].size(), header.size()) << "CSV row " << r;
        for (std::size_t c = 0; c < header.size(); ++c) {
            EXPECT_EQ(rows[r][c].find("nan"), std::string::npos) << header[c];
            EXPECT_EQ(rows[r][c].find("inf"), std::string::npos) << header[c];
        }
        EXPECT_EQ(rows[r][0], j["rows"][r - 1]["scene"].get<std::string>());
        EXPECT_EQ(std::stoi(rows[r][3]), j["rows"][r - 1]["frames"].get<int>());
    }
}

TEST_F(BenchQuick, PlotIsAReadablePng) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    auto in = OIIO::ImageInput::open((*dir_ / "time_vs_error.png").string());
    ASSERT_TRUE(in) << OIIO::geterror();
    const auto& spec = in->spec();
    EXPECT_GE(spec.width, 400);
    EXPECT_GE(spec.height, 300);
    std::vector<unsigned char> pixels(static_cast<std::size_t>(spec.width) * spec.height * spec.nchannels);
    ASSERT_TRUE(in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UINT8, pixels.data()));
    // Points are drawn in colour on a white page: some pixel must be neither white nor grey.
    bool coloured = false;
    for (std::size_t i = 0; i + 2 < pixels.size() && !coloured; i += static_cast<std::size_t>(spec.nchannels)) {
        coloured = std::abs(pixels[i] - pixels[i + 1]) > 60 || std::abs(pixels[i + 1] - pixels[i + 2]) > 60;
    }
    EXPECT_TRUE(coloured);
}

// The scene decides, not a fixed sequence: overcast and twilight need fewer frames than a
// clear sky with a high sun.
TEST_F(BenchQuick, DimScenesTakeFewerFramesThanClearHighSun) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    std::map<std::string, int> frames;  // "scene/strategy"
    const auto j = report();
    for (const auto& row : j["rows"]) {
        if (row["merge"] != "inverse_variance") continue;
        frames[row["scene"].get<std::string>() + "/" + row["strategy"].get<std::string>()] = row["frames"].get<int>();
    }
    for (const std::string strategy : {"paper", "predictive"}) {
        SCOPED_TRACE(strategy);
        ASSERT_TRUE(frames.count("clear_high_sun/" + strategy));
        ASSERT_TRUE(frames.count("overcast/" + strategy));
        ASSERT_TRUE(frames.count("twilight/" + strategy));
        EXPECT_LT(frames["overcast/" + strategy], frames["clear_high_sun/" + strategy]);
        EXPECT_LT(frames["twilight/" + strategy], frames["clear_high_sun/" + strategy]);
    }
}

TEST(BenchCli, RejectsUnknownOptionsAndBadSizes) {
    const fs::path log = fs::temp_directory_path() / ("skyprobe-bench-usage-" + std::to_string(::getpid()));
    EXPECT_EQ(run_skyprobe("bench --no-such-option", log).exit_code, 2);
    const CliRun bad_size = run_skyprobe("bench --quick --size 600by400", log);
    EXPECT_EQ(bad_size.exit_code, 2);
    EXPECT_NE(bad_size.output.find("--size"), std::string::npos) << bad_size.output;
    fs::remove(log);
}

}  // namespace
