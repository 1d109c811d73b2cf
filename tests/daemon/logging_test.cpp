// Log lines are one line each whatever a client sends: a decoded path with a newline cannot
// start a forged entry, in either format.
#include "skyprobe/daemon/logging.hpp"

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <string>

namespace skyprobe::daemon {
namespace {

std::string logged(const std::string& format, const std::string& value) {
    testing::internal::CaptureStderr();
    configure_logging("info", format);
    spdlog::info("event=http path={}", value);
    spdlog::default_logger()->flush();
    return testing::internal::GetCapturedStderr();
}

TEST(Logging, ControlCharactersInValuesCannotForgeLines) {
    const std::string forged = "/x\n2026-12-18T00:00:00.000Z info event=forged\r\x7f";
    for (const char* format : {"text", "json"}) {
        const std::string out = logged(format, forged);
        EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << format << ": " << out;
        EXPECT_EQ(out.find('\r'), std::string::npos) << format;
        EXPECT_NE(out.find("event=forged"), std::string::npos) << format;  // kept, escaped, on the same line
    }
    EXPECT_NE(logged("text", forged).find("/x\\x0a2026"), std::string::npos);
    configure_logging("info", "text");
}

}  // namespace
}  // namespace skyprobe::daemon
