// `skyprobe bench --quick` end to end, as CI runs it: the real binary in a subprocess, its files
// read back and parsed, and the qualitative properties the bench exists to show. No timing asserts.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

namespace fs = std::filesystem;

namespace {

const fs::path kBinary = fs::path(SKYPROBE_BINARY_DIR) / "bin" / "skyprobe";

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

// A scratch directory for one test, and a log file beside it: both removed when the test ends,
// whether its assertions held or not.
class ScratchDir {
public:
    explicit ScratchDir(const std::string& name)
        : path_(fs::temp_directory_path() / (name + "-" + std::to_string(::getpid()))) {
        fs::remove_all(path_);
    }
    ~ScratchDir() {
        std::error_code ignored;
        fs::remove_all(path_, ignored);
        fs::remove(log(), ignored);
    }
    ScratchDir(const ScratchDir&) = delete;
    ScratchDir& operator=(const ScratchDir&) = delete;
    const fs::path& path() const { return path_; }
    fs::path log() const { return path_.string() + ".log"; }

private:
    fs::path path_;
};

nlohmann::json read_json(const fs::path& file) {
    std::ifstream in(file);
    return nlohmann::json::parse(in);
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
        // A sky without any valid sample (twilight through the ND filter) has no sky error: null,
        // never a 0 that would read as perfect.
        if (row["scored_pixels"].get<long long>() == 0) {
            EXPECT_EQ(row["no_sample_fraction"].get<double>(), 1.0);
            EXPECT_TRUE(row["sky_rel_rms"].is_null());
            EXPECT_TRUE(row["sky_rel_p99"].is_null());
        }
        EXPECT_GT(row["sky_pixels"].get<long long>(), 0);
        std::vector<const char*> keys{"ghi_err", "no_sample_fraction", "capture_s", "peak_memory_mib"};
        if (row["scored_pixels"].get<long long>() > 0) keys.insert(keys.end(), {"sky_rel_rms", "sky_rel_p99"});
        for (const char* key : keys) {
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

TEST_F(BenchQuick, SunAndGhiAreScoredAgainstTheScenesTruthWithTheSamplingInItsOwnColumns) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    EXPECT_NE(run_->output.find("| sun energy err % | sun sampling err % | GHI err % | GHI sampling err % |"),
              std::string::npos)
        << run_->output;
    const auto header = read_csv(*dir_ / "bench.csv").front();
    EXPECT_NE(std::find(header.begin(), header.end(), "sun_sampling_err"), header.end());
    EXPECT_NE(std::find(header.begin(), header.end(), "ghi_sampling_err"), header.end());
    EXPECT_NE(std::find(header.begin(), header.end(), "sky_sampling_rel_rms"), header.end());
    EXPECT_NE(run_->output.find("| sky rel RMS % | sky sampling RMS % |"), std::string::npos);
    int with_sun = 0;
    const auto j = report();
    for (const auto& row : j["rows"]) {
        SCOPED_TRACE(row.dump());
        if (row["sun_energy_err"].is_null()) {
            EXPECT_TRUE(row["sun_sampling_err"].is_null());
            continue;
        }
        ++with_sun;
        const double probe = row["sun_energy_probe_lux"].get<double>();
        const double sampled = row["sun_energy_sampled_lux"].get<double>();
        const double truth = row["sun_energy_truth_lux"].get<double>();
        ASSERT_GT(sampled, 0.0);
        EXPECT_NEAR(row["sun_energy_err"].get<double>(), std::abs(probe - truth) / truth, 1e-12);
        EXPECT_NEAR(row["sun_merge_err"].get<double>(), std::abs(probe - sampled) / sampled, 1e-12);
        EXPECT_NEAR(row["sun_sampling_err"].get<double>(), (sampled - truth) / truth, 1e-12);
        const double ghi_probe = row["ghi_probe_lux"].get<double>();
        const double ghi_sampled = row["ghi_sampled_lux"].get<double>();
        const double ghi_truth = row["ghi_truth_lux"].get<double>();
        ASSERT_GT(ghi_sampled, 0.0);
        EXPECT_NEAR(row["ghi_err"].get<double>(), std::abs(ghi_probe - ghi_truth) / ghi_truth, 1e-12);
        EXPECT_NEAR(row["ghi_merge_err"].get<double>(), std::abs(ghi_probe - ghi_sampled) / ghi_sampled, 1e-12);
        EXPECT_NEAR(row["ghi_sampling_err"].get<double>(), (ghi_sampled - ghi_truth) / ghi_truth, 1e-12);
        if (row["scored_pixels"].get<long long>() > 0) {
            ASSERT_TRUE(row["sky_sampling_rel_rms"].is_number());
            EXPECT_GE(row["sky_sampling_rel_rms"].get<double>(), 0.0);
        }
    }
    EXPECT_GE(with_sun, 4);
}

// The sky products' columns: the same list in the table, the CSV and the JSON, each figure against
// the same products of the scene's truth.
TEST_F(BenchQuick, ProductsAreScoredAgainstTheTruthsProductsInEveryOutput) {
    ASSERT_EQ(run_->exit_code, 0) << run_->output;
    const std::vector<std::string> keys{"products_ghi_err",           "products_dhi_err",
                                        "products_dni_err",           "products_vertical_n_err",
                                        "products_vertical_e_err",    "products_vertical_s_err",
                                        "products_vertical_w_err",    "products_sun_direction_err_deg",
                                        "products_cloud_fraction_err"};
    EXPECT_NE(run_->output.find("| products ms | peak MiB |"), std::string::npos) << run_->output;
    EXPECT_NE(run_->output.find("| products GHI err % | DHI err % | DNI err % | vertical N err % | vertical E err % "
                                "| vertical S err % | vertical W err % | sun direction err deg | cloud fraction "
                                "err pp | flags |"),
              std::string::npos)
        << run_->output;
    const auto csv_rows = read_csv(*dir_ / "bench.csv");
    const auto& header = csv_rows.front();
    const auto column = [&](const std::string& key) {
        const auto it = std::find(header.begin(), header.end(), key);
        EXPECT_NE(it, header.end()) << key;
        return static_cast<std::size_t>(it - header.begin());
    };
    const auto j = report();
    ASSERT_EQ(csv_rows.size(), j["rows"].size() + 1);
    std::map<std::string, nlohmann::json> clear;  // strategy -> the clear_high_sun inverse-variance row
    for (std::size_t r = 0; r < j["rows"].size(); ++r) {
        const auto& row = j["rows"][r];
        SCOPED_TRACE(row.dump());
        EXPECT_TRUE(std::isfinite(row["cpu_ms"]["products"].get<double>()));
        EXPECT_GT(row["cpu_ms"]["products"].get<double>(), 0.0);
        EXPECT_NEAR(std::stod(csv_rows[r + 1][column("cpu_ms_products")]), row["cpu_ms"]["products"].get<double>(),
                    1e-3 * row["cpu_ms"]["products"].get<double>());
        for (const auto& key : keys) {
            const std::string cell = csv_rows[r + 1][column(key)];
            if (row[key].is_null()) {
                EXPECT_TRUE(cell.empty()) << key;
                continue;
            }
            ASSERT_TRUE(std::isfinite(row[key].get<double>())) << key;
            EXPECT_NEAR(std::stod(cell), row[key].get<double>(), 1e-6 * (1.0 + std::abs(row[key].get<double>())))
                << key;
        }
        // Illuminance is defined on every scene the quick run has (twilight included: the sky is lit).
        EXPECT_TRUE(row["products_ghi_err"].is_number());
        if (row["scene"] == "clear_high_sun" && row["merge"] == "inverse_variance")
            clear[row["strategy"].get<std::string>()] = row;
    }
    ASSERT_TRUE(clear.count("paper"));
    for (const auto& [strategy, row] : clear) {
        SCOPED_TRACE(strategy);
        // A clear high sun: the measured light and the clear sky are both there to score.
        ASSERT_TRUE(row["products_sun_direction_err_deg"].is_number());
        EXPECT_LT(row["products_sun_direction_err_deg"].get<double>(), 2.0);
        EXPECT_LT(std::abs(row["products_dhi_err"].get<double>()), 0.05);
        ASSERT_TRUE(row["products_cloud_fraction_err"].is_number());
        EXPECT_LT(std::abs(row["products_cloud_fraction_err"].get<double>()), 0.05);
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

// A small equirectangular sky (2:1, row 0 at the zenith): brighter towards the horizon and with
// a brighter eastern half, so the bench has structure to get right.
void write_equirect_sky(const fs::path& path, int width_px, int height_px) {
    std::vector<float> rgb(static_cast<std::size_t>(width_px) * static_cast<std::size_t>(height_px) * 3);
    for (int y = 0; y < height_px; ++y) {
        const double elevation_deg = 90.0 - 180.0 * (y + 0.5) / height_px;
        for (int x = 0; x < width_px; ++x) {
            const double cd_m2 =
                elevation_deg < 0.0 ? 500.0 : (4000.0 + 60.0 * (90.0 - elevation_deg)) * (x < width_px / 2 ? 1.5 : 1.0);
            float* p = &rgb[3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px) +
                                 static_cast<std::size_t>(x))];
            p[0] = static_cast<float>(cd_m2 * 0.9);
            p[1] = static_cast<float>(cd_m2);
            p[2] = static_cast<float>(cd_m2 * 1.2);
        }
    }
    OIIO::ImageSpec spec(width_px, height_px, 3, OIIO::TypeDesc::FLOAT);
    auto out = OIIO::ImageOutput::create(path.string());
    ASSERT_TRUE(out) << OIIO::geterror();
    ASSERT_TRUE(out->open(path.string(), spec)) << out->geterror();
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, rgb.data())) << out->geterror();
    ASSERT_TRUE(out->close());
}

TEST(BenchEnvMap, AnEquirectangularExrIsASceneScoredAgainstItself) {
    const ScratchDir scratch("skyprobe-bench-envmap");
    const fs::path& dir = scratch.path();
    fs::create_directories(dir);
    write_equirect_sky(dir / "sky.exr", 128, 64);
    const CliRun run =
        run_skyprobe("bench --scenes env_map --env-map " + (dir / "sky.exr").string() +
                         " --env-scale 2 --strategies paper,predictive --size 320x214 --out " + (dir / "out").string(),
                     dir / "stdout.txt");
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const auto j = read_json(dir / "out" / "bench.json");
    ASSERT_EQ(j["rows"].size(), 3u) << "paper, predictive and the hat-weighted bracket1 row";
    for (const auto& row : j["rows"]) {
        SCOPED_TRACE(row.dump());
        EXPECT_EQ(row["scene"], "env_map");
        EXPECT_GE(row["frames"].get<int>(), 1);
        EXPECT_GT(row["scored_pixels"].get<long long>(), 1000);
        // The map's sky is smooth and well inside the sensor's range: every production probe
        // recovers it closely, and its illuminance with it.
        if (row["merge"] == "inverse_variance") {
            EXPECT_LT(row["sky_rel_rms"].get<double>(), 0.05);
            EXPECT_LT(row["ghi_err"].get<double>(), 0.05);
            EXPECT_LT(row["no_sample_fraction"].get<double>(), 0.01);
        }
    }
    // The truth is the map (scaled by --env-scale), not the procedural sky: a uniform-ish sky of
    // ~2 x 4000..9400 cd/m2 has GHI of order pi x 1e4 lux.
    const double ghi_truth = j["rows"][0]["ghi_truth_lux"].get<double>();
    EXPECT_GT(ghi_truth, 2.0e4);
    EXPECT_LT(ghi_truth, 8.0e4);
}

TEST(BenchEnvMap, AMapThatIsNotTwoToOneIsRejectedByName) {
    const ScratchDir scratch("skyprobe-bench-envmap-bad");
    const fs::path& dir = scratch.path();
    fs::create_directories(dir);
    write_equirect_sky(dir / "square.exr", 64, 64);
    const CliRun run = run_skyprobe("bench --scenes env_map --env-map " + (dir / "square.exr").string() +
                                        " --strategies paper --no-hat --size 128x86",
                                    dir / "stdout.txt");
    EXPECT_NE(run.exit_code, 0);
    EXPECT_NE(run.output.find("square.exr"), std::string::npos) << run.output;
    EXPECT_NE(run.output.find("2:1"), std::string::npos) << run.output;
}

nlohmann::json last_json_line(const std::string& output) {
    std::stringstream ss(output);
    std::string line, last;
    while (std::getline(ss, line)) {
        if (!line.empty() && line.front() == '{') last = line;
    }
    return nlohmann::json::parse(last);
}

TEST(BenchFramesOut, EveryToolsSunIsDecomposedWithTheSampledTruthWrittenNextToTheTruth) {
    const ScratchDir scratch("skyprobe-bench-frames");
    const fs::path& dir = scratch.path();
    const fs::path out = dir / "clear_high_sun";
    const CliRun dump =
        run_skyprobe("bench --frames-out " + out.string() + " --scene clear_high_sun --strategy paper --size 600x400",
                     scratch.log());
    ASSERT_EQ(dump.exit_code, 0) << dump.output;
    ASSERT_TRUE(fs::exists(out / "truth_sampled.exr"));
    {
        auto in = OIIO::ImageInput::open((out / "truth_sampled.exr").string());
        ASSERT_TRUE(in) << OIIO::geterror();
        EXPECT_EQ(in->spec().width, 300) << "developed half size, the scoring grid";
        EXPECT_EQ(in->spec().height, 200);
    }
    const std::string common = " --truth " + (out / "truth.exr").string() + " --calibration " +
                               (out / "calibration.json").string() + " --scene-json " + (out / "scene.json").string();
    // The scene's truth scored as a tool's output: no error against the scene; against the sampled
    // truth it differs by exactly the sampling; its sky is perfect.
    const CliRun as_truth = run_skyprobe("bench --score " + (out / "truth.exr").string() + common, scratch.log());
    ASSERT_EQ(as_truth.exit_code, 0) << as_truth.output;
    const auto t = last_json_line(as_truth.output);
    const double sampling = t["sun_sampling_err"].get<double>();
    EXPECT_GT(std::abs(sampling), 0.01) << "a one-pixel disc at 600x400";
    EXPECT_LT(t["sun_energy_err"].get<double>(), 1e-6);
    EXPECT_NEAR(t["sun_merge_err"].get<double>(), std::abs(sampling) / (1.0 + sampling), 1e-6);
    const double ghi_sampling = t["ghi_sampling_err"].get<double>();
    EXPECT_LT(t["ghi_err"].get<double>(), 1e-6);
    EXPECT_NEAR(t["ghi_merge_err"].get<double>(), std::abs(ghi_sampling) / (1.0 + ghi_sampling), 1e-6);
    EXPECT_LT(t["sky_rel_rms"].get<double>(), 1e-6);
    // The sampled truth scored as a tool's output: a perfect merge.
    const CliRun as_sampled =
        run_skyprobe("bench --score " + (out / "truth_sampled.exr").string() + common, scratch.log());
    ASSERT_EQ(as_sampled.exit_code, 0) << as_sampled.output;
    EXPECT_LT(last_json_line(as_sampled.output)["sun_merge_err"].get<double>(), 1e-6);
    EXPECT_LT(last_json_line(as_sampled.output)["ghi_merge_err"].get<double>(), 1e-6);
    // Our probe (its own grid, with its validity): the same sampled truth, so the same sampling figure.
    std::string frames;
    for (const auto& f : fs::directory_iterator(out / "frames")) frames += " " + f.path().string();
    const CliRun merge = run_skyprobe("merge" + frames + " --calibration " + (out / "calibration.json").string() +
                                          " --out " + (out / "skyprobe.exr").string(),
                                      scratch.log());
    ASSERT_EQ(merge.exit_code, 0) << merge.output;
    const CliRun as_probe = run_skyprobe("bench --score " + (out / "skyprobe.exr").string() + common, scratch.log());
    ASSERT_EQ(as_probe.exit_code, 0) << as_probe.output;
    const auto p = last_json_line(as_probe.output);
    EXPECT_NEAR(p["sun_sampling_err"].get<double>(), sampling, 1e-9);
    EXPECT_TRUE(std::isfinite(p["sun_energy_err"].get<double>()));
    // Without the sampled truth the score refuses, naming the file it looked for.
    fs::remove(out / "truth_sampled.exr");
    const CliRun missing = run_skyprobe("bench --score " + (out / "truth.exr").string() + common, scratch.log());
    EXPECT_NE(missing.exit_code, 0);
    EXPECT_NE(missing.output.find("truth_sampled.exr"), std::string::npos) << missing.output;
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

// A whole simulated day, coarse (one slot an hour): the summary's counts agree with each other and
// with the per-probe CSV, which holds every probe of every strategy in slot order.
TEST(BenchDay, SummaryAndPerProbeCsvAgree) {
    const ScratchDir scratch("skyprobe-bench-day");
    const fs::path& dir = scratch.path();
    const CliRun run = run_skyprobe("bench --day 2026-03-20 --interval 3600 --out " + dir.string(), scratch.log());
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const nlohmann::json day = read_json(dir / "bench.json").at("day");
    EXPECT_EQ(day.at("slots").get<int>(), 24);
    const int night = day.at("night_skipped").get<int>();
    EXPECT_GT(night, 6);  // an equinox: about half the day is night
    EXPECT_LT(night, 18);
    const auto rows = read_csv(dir / "day_probes.csv");
    ASSERT_FALSE(rows.empty());
    const std::vector<std::string>& header = rows.front();
    auto column = [&](const std::string& name) {
        const auto it = std::find(header.begin(), header.end(), name);
        EXPECT_NE(it, header.end()) << name;
        return static_cast<std::size_t>(it - header.begin());
    };
    const std::size_t strategy_col = column("strategy"), frames_col = column("frames"),
                      exposures_col = column("exposures"), slot_col = column("slot_utc"),
                      bound_col = column("bound_frames"), bound_exposures_col = column("bound_exposures");
    std::map<std::string, int> probes, frames, bound;
    std::string previous_slot;
    for (std::size_t i = 1; i < rows.size(); ++i) {
        ASSERT_EQ(rows[i].size(), header.size()) << "row " << i;
        EXPECT_GE(rows[i][slot_col], previous_slot) << "row " << i;
        previous_slot = rows[i][slot_col];
        ++probes[rows[i][strategy_col]];
        const int n = std::stoi(rows[i][frames_col]);
        frames[rows[i][strategy_col]] += n;
        EXPECT_EQ(std::count(rows[i][exposures_col].begin(), rows[i][exposures_col].end(), ';'), n - 1) << "row " << i;
        // The coverage bound of the slot's scene, with the frames that reach it.
        const int b = std::stoi(rows[i][bound_col]);
        bound[rows[i][strategy_col]] += b;
        // (0 when the sky lies beyond the camera's reach, a twilight sky through the ND filter.)
        EXPECT_EQ(std::count(rows[i][bound_exposures_col].begin(), rows[i][bound_exposures_col].end(), ';'),
                  std::max(b - 1, 0))
            << "row " << i;
        EXPECT_EQ(rows[i][bound_exposures_col].empty(), b == 0) << "row " << i;
    }
    ASSERT_EQ(day.at("strategies").size(), 3u);
    for (const auto& s : day.at("strategies")) {
        const std::string name = s.at("strategy");
        EXPECT_EQ(s.at("probes").get<int>(), 24 - night) << name;
        EXPECT_EQ(probes[name], 24 - night) << name;
        EXPECT_EQ(s.at("total_frames").get<int>(), frames[name]) << name;
        EXPECT_NEAR(s.at("mean_bound_frames").get<double>(), static_cast<double>(bound[name]) / probes[name], 1e-9)
            << name;
        EXPECT_NEAR(s.at("mean_excess_frames").get<double>(),
                    static_cast<double>(frames[name] - bound[name]) / probes[name], 1e-9)
            << name;
    }
}

// The frames written for the peers are the frames the bench row takes: the same analysis as the
// pipeline, whose sun pixels are never tolerated as defects. fast_clouds at 1200x800 with paper
// is a case where tolerating them stopped the bright loop a frame early (6 frames, not 7).
TEST(BenchFramesOut, TakesTheFramesTheBenchRowTakes) {
    const ScratchDir scratch("skyprobe-bench-same-frames");
    const fs::path& dir = scratch.path();
    const CliRun row = run_skyprobe(
        "bench --size 1200x800 --scenes fast_clouds --strategies paper --no-hat --out " + (dir / "row").string(),
        scratch.log());
    ASSERT_EQ(row.exit_code, 0) << row.output;
    const nlohmann::json rows = read_json(dir / "row" / "bench.json").at("rows");
    ASSERT_EQ(rows.size(), 1u);
    const CliRun dump = run_skyprobe(
        "bench --frames-out " + (dir / "frames").string() + " --scene fast_clouds --strategy paper --size 1200x800",
        scratch.log());
    ASSERT_EQ(dump.exit_code, 0) << dump.output;
    EXPECT_EQ(last_json_line(dump.output).at("frames").get<int>(), rows[0].at("frames").get<int>()) << dump.output;
}

// bracket1 runs from 1/8000 s f/16 to 2 s f/4 over 130 s. Under a moving overcast its first frame
// (also its shortest) sees nothing valid, and the sky and the sun's surround come from its last
// frames, two minutes later: the probe must say so (its reference times are the moments those frames
// measured), or against the truth at the first frame the sky was 7% and the sun's energy 8% off,
// unflagged. Twilight, with the sun below the horizon, is the same: all sky, seen by the last frame.
TEST(BenchMoments, AProbeIsScoredAtTheMomentItsFramesMeasured) {
    const ScratchDir scratch("skyprobe-bench-moments");
    const CliRun run =
        run_skyprobe("bench --size 600x400 --scenes overcast,twilight --strategies bracket1 --no-hat --out " +
                         scratch.path().string(),
                     scratch.log());
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const nlohmann::json rows = read_json(scratch.path() / "bench.json").at("rows");
    ASSERT_EQ(rows.size(), 2u);
    for (const auto& row : rows) {
        SCOPED_TRACE(row.dump());
        EXPECT_EQ(row.at("frames").get<int>(), 19);
        ASSERT_TRUE(row.at("sun_energy_err").is_number());
        EXPECT_LT(std::abs(row.at("sun_energy_err").get<double>()), 0.01);
        EXPECT_LT(std::abs(row.at("ghi_err").get<double>()), 0.01);
        if (row.at("scene") == "overcast") {
            EXPECT_LT(row.at("sky_rel_rms").get<double>(), 0.015);
            EXPECT_TRUE(row.at("flags").empty());
        }
    }
}

namespace {

// The dusk sweep on the simulator, 2 s frames at f/4 behind the 3.0 ND filter: with ISO up to 3200
// a clear sky stays measured (95% of its pixels valid) down to the sun at −3°, which at ISO 100
// it is not; below, the share falls and the daemon would skip the probe. (The sky's error there is
// shot noise: the photons of 2 s at f/4 through the filter, which no ISO adds.)
TEST(BenchDusk, GainedFramesKeepAClearDuskMeasuredDownToMinusThreeDegrees) {
    const ScratchDir scratch("skyprobe-bench-dusk");
    const fs::path& dir = scratch.path();
    const CliRun run = run_skyprobe("bench --dusk --size 300x200 --out " + dir.string(), scratch.log());
    ASSERT_EQ(run.exit_code, 0) << run.output;
    EXPECT_NE(run.output.find("## Dusk sweep"), std::string::npos);
    const nlohmann::json rows = read_json(dir / "bench.json").at("dusk");
    // 2 weathers x (15 elevations + the daytime reference) x 2 strategies.
    ASSERT_EQ(rows.size(), 64u);
    int skipped = 0;
    for (const auto& r : rows) {
        const std::string weather = r.at("weather"), strategy = r.at("strategy");
        const double elevation = r.at("sun_elevation_deg");
        SCOPED_TRACE(weather + " " + strategy + " " + std::to_string(elevation));
        EXPECT_LE(r.at("max_iso").get<int>(), 3200);
        EXPECT_LE(r.at("longest_exposure_s").get<double>(), 2.0 + 1e-9);
        const double valid = r.at("valid_sky_fraction").get<double>();
        EXPECT_EQ(r.at("archived").get<bool>(), valid >= 0.5);
        EXPECT_EQ(r.at("sky_rel_rms").is_null(), valid == 0.0);
        skipped += r.at("archived").get<bool>() ? 0 : 1;
        if (weather == "clear" && elevation >= -3.0) {
            EXPECT_GE(valid, 0.95);
        }
        if (weather == "clear" && elevation <= 0.0) {
            EXPECT_GT(r.at("max_iso").get<int>(), 100);
        }
    }
    EXPECT_GT(skipped, 0) << "the sweep reaches skies too dark to measure";

    // The same sweep at ISO 100: the sky at −3° is no longer measured.
    const ScratchDir base_scratch("skyprobe-bench-dusk-iso100");
    const CliRun base = run_skyprobe(
        "bench --dusk --size 300x200 --strategies paper --max-iso 100 --out " + base_scratch.path().string(),
        base_scratch.log());
    ASSERT_EQ(base.exit_code, 0) << base.output;
    for (const auto& r : read_json(base_scratch.path() / "bench.json").at("dusk")) {
        EXPECT_EQ(r.at("max_iso").get<int>(), 100);
        if (r.at("weather") == "clear" && r.at("sun_elevation_deg").get<double>() == -3.0) {
            EXPECT_LT(r.at("valid_sky_fraction").get<double>(), 0.5);
        }
    }
}

}  // namespace
