// `skyprobe bench --out` loads its plot renderer (libskyprobe_plot.so) at run time: found next to
// the executable or at its installed location relative to it, and a clear error naming every path
// tried when it is in neither. The binary is copied into a scratch tree to control what is there.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace skyprobe {
namespace {

namespace fs = std::filesystem;

const fs::path kBuiltCli = fs::path(SKYPROBE_BINARY_DIR) / "bin" / "skyprobe";
const fs::path kBuiltModule = fs::path(SKYPROBE_BINARY_DIR) / "bin" / "libskyprobe_plot.so";

struct Result {
    int exit_code = -1;
    std::string err;
};

std::string quote(const std::string& s) { return "'" + s + "'"; }

// A one-scene, one-strategy bench on tiny frames: it reaches the plot in about a second.
Result small_bench(const fs::path& binary, const fs::path& out) {
    const fs::path err_file = out.parent_path() / "stderr.txt";
    const std::string cmd = quote(binary.string()) +
                            " bench --scenes overcast --strategies paper --size 120x80 --no-hat --out " +
                            quote(out.string()) + " >/dev/null 2>" + quote(err_file.string());
    Result r;
    const int status = std::system(cmd.c_str());
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::stringstream ss;
    ss << std::ifstream(err_file).rdbuf();
    r.err = ss.str();
    return r;
}

// The "  PATH: dlerror" lines of the loader's error, in the order tried.
std::vector<fs::path> paths_tried(const std::string& err) {
    std::vector<fs::path> paths;
    std::istringstream in(err);
    for (std::string line; std::getline(in, line);) {
        if (line.rfind("  /", 0) != 0) continue;
        paths.emplace_back(line.substr(2, line.find(": ") - 2));
    }
    return paths;
}

class PlotModule : public ::testing::Test {
protected:
    void SetUp() override {
        ASSERT_TRUE(fs::exists(kBuiltCli)) << "build the skyprobe target";
        ASSERT_TRUE(fs::exists(kBuiltModule)) << "the skyprobe target builds skyprobe_plot";
        std::random_device rd;
        root_ = fs::temp_directory_path() / ("skyprobe-plot-" + std::to_string(rd()));
        fs::create_directories(root_ / "bin");
        fs::copy_file(kBuiltCli, root_ / "bin" / "skyprobe");
    }
    void TearDown() override { fs::remove_all(root_); }
    fs::path root_;
};

TEST_F(PlotModule, MissingModuleFailsBeforeTheRunNamingEveryPathTriedAndWhy) {
    const Result r = small_bench(root_ / "bin" / "skyprobe", root_ / "out");
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find("libskyprobe_plot.so"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("cannot open shared object file"), std::string::npos) << r.err;  // dlerror()
    const auto tried = paths_tried(r.err);
    ASSERT_EQ(tried.size(), 2u) << r.err;
    EXPECT_EQ(tried[0], root_ / "bin" / "libskyprobe_plot.so");
    EXPECT_EQ(tried[1].filename(), "libskyprobe_plot.so");
    EXPECT_NE(tried[1].parent_path(), tried[0].parent_path());
    // Checked before the matrix ran: no table, no plot.
    EXPECT_FALSE(fs::exists(root_ / "out" / "bench.md"));
    EXPECT_FALSE(fs::exists(root_ / "out" / "time_vs_error.png"));
}

TEST_F(PlotModule, FoundNextToTheExecutable) {
    fs::copy_file(kBuiltModule, root_ / "bin" / "libskyprobe_plot.so");
    const Result r = small_bench(root_ / "bin" / "skyprobe", root_ / "out");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_GT(fs::file_size(root_ / "out" / "time_vs_error.png"), 1000u);
}

TEST_F(PlotModule, FoundAtTheInstalledLocationRelativeToTheExecutable) {
    const Result missing = small_bench(root_ / "bin" / "skyprobe", root_ / "out");
    const auto tried = paths_tried(missing.err);
    ASSERT_EQ(tried.size(), 2u) << missing.err;
    const fs::path installed = tried[1];
    // The installed location is under the same prefix as the binary (a relocatable install).
    EXPECT_EQ(installed.string().rfind(root_.string(), 0), 0u) << installed;
    fs::create_directories(installed.parent_path());
    fs::copy_file(kBuiltModule, installed);
    const Result r = small_bench(root_ / "bin" / "skyprobe", root_ / "out");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_GT(fs::file_size(root_ / "out" / "time_vs_error.png"), 1000u);
}

TEST_F(PlotModule, AFileThatIsNotAModuleIsReportedWithTheLoadersReason) {
    std::ofstream(root_ / "bin" / "libskyprobe_plot.so") << std::string(4096, 'x');  // not an ELF file
    const Result r = small_bench(root_ / "bin" / "skyprobe", root_ / "out");
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find((root_ / "bin" / "libskyprobe_plot.so").string() + ": "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("invalid ELF header"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace skyprobe
