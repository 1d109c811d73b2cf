// What the two programs say to a person who asks: --help is plain usage on stdout (no log
// timestamps) with exit 0, --version names the version and the git revision of the build.
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <regex>
#include <string>

#include <gtest/gtest.h>

#include "daemon/daemon_test_support.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;

struct Output {
    std::string stdout_text;
    int exit_code = -1;
};

// Runs `binary args` with stderr discarded; its stdout and exit code.
Output run_stdout(const fs::path& binary, const std::string& args) {
    const std::string cmd = "'" + binary.string() + "' " + args + " 2>/dev/null";
    FILE* pipe = ::popen(cmd.c_str(), "r");
    if (!pipe) throw std::runtime_error("popen failed: " + cmd);
    Output out;
    std::array<char, 4096> buffer{};
    std::size_t n;
    while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) out.stdout_text.append(buffer.data(), n);
    const int status = ::pclose(pipe);
    out.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return out;
}

fs::path cli_path() { return fs::path(SKYPROBE_BINARY_DIR) / "bin" / "skyprobe"; }

TEST(ProgramWords, DaemonHelpIsPlainUsageOnStdout) {
    const Output out = run_stdout(skyprobed_path(), "--help");
    EXPECT_EQ(out.exit_code, 0);
    EXPECT_EQ(out.stdout_text.rfind("usage: skyprobed ", 0), 0u) << out.stdout_text;
    EXPECT_EQ(out.stdout_text.find("info"), std::string::npos) << "a log line, not plain usage:\n" << out.stdout_text;
}

TEST(ProgramWords, BadDaemonCommandLineSendsUsageToStderrNotStdout) {
    const Output out = run_stdout(skyprobed_path(), "--frobnicate");
    EXPECT_EQ(out.exit_code, 64);
    EXPECT_EQ(out.stdout_text.find("usage:"), std::string::npos) << out.stdout_text;
}

TEST(ProgramWords, BothProgramsNameTheirVersionAndRevision) {
    const std::regex version_line(R"((skyprobed|skyprobe) \d+\.\d+\.\d+ \(git [0-9a-zA-Z._-]+\)\n)");
    for (const fs::path& binary : {skyprobed_path(), cli_path()}) {
        const Output out = run_stdout(binary, "--version");
        EXPECT_EQ(out.exit_code, 0) << binary;
        EXPECT_TRUE(std::regex_match(out.stdout_text, version_line)) << binary << ": " << out.stdout_text;
        EXPECT_EQ(out.stdout_text.rfind(binary.filename().string() + " ", 0), 0u) << out.stdout_text;
    }
}

}  // namespace
}  // namespace skyprobe::daemon
