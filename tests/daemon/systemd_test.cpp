// systemd for real: skyprobed under a NOTIFY_SOCKET of our own (the datagrams systemd would get:
// READY, STATUS, WATCHDOG pings at their cadence, STOPPING on SIGTERM), and `cmake --install`
// into a temporary prefix, checked file by file and verified with systemd-analyze.
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>

#include <cstring>
#include <system_error>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

// The receiving end of sd_notify: a unix datagram socket bound to a path.
class NotifySocket {
public:
    explicit NotifySocket(const fs::path& path) : path_(path) {
        fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
        if (fd_ < 0) throw std::system_error(errno, std::generic_category(), "socket");
        sockaddr_un addr{};
        addr.sun_family = AF_UNIX;
        if (path.string().size() >= sizeof addr.sun_path)
            throw std::runtime_error("socket path too long: " + path.string());
        std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
        if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
            throw std::system_error(errno, std::generic_category(), "bind " + path.string());
        }
    }
    ~NotifySocket() {
        ::close(fd_);
        std::error_code ec;
        fs::remove(path_, ec);
    }
    // The next datagram, or empty after `timeout`.
    std::optional<std::string> receive(std::chrono::milliseconds timeout) {
        pollfd p{fd_, POLLIN, 0};
        if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return std::nullopt;
        char buf[4096];
        const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
        if (n < 0) return std::nullopt;
        return std::string(buf, static_cast<std::size_t>(n));
    }

private:
    fs::path path_;
    int fd_ = -1;
};

struct Datagram {
    Clock::time_point at;
    std::string text;
};

bool has_line(const std::string& datagram, const std::string& line) {
    std::istringstream in(datagram);
    std::string l;
    while (std::getline(in, l)) {
        if (l == line) return true;
    }
    return false;
}

TEST(SystemdNotify, ReadyStatusWatchdogAndStoppingReachTheNotifySocket) {
    TempDir dir("notify");
    NotifySocket socket(dir.path / "notify.sock");
    // An hour before dawn at 60x: the loop sleeps, so the pings come from its sleep slices.
    DaemonConfig c = simulator_config(dir.path / "data", 3600s, 60.0);
    const fs::path config = dir.path / "skyprobed.json";
    write_text(config, to_json(c).dump(2));
    constexpr auto kWatchdog = 2s;  // WatchdogSec: skyprobed pings at half of it
    Daemon d({"--config", config.string()}, dir.path / "run.log",
             {"NOTIFY_SOCKET=" + (dir.path / "notify.sock").string(),
              "WATCHDOG_USEC=" + std::to_string(std::chrono::microseconds(kWatchdog).count())});

    std::vector<Datagram> got;
    auto collect_until = [&](const std::function<bool()>& done, std::chrono::milliseconds timeout) {
        const auto deadline = Clock::now() + timeout;
        while (!done() && Clock::now() < deadline) {
            if (auto m = socket.receive(100ms)) got.push_back({Clock::now(), *m});
        }
        return done();
    };
    auto ready_index = [&]() -> std::optional<std::size_t> {
        for (std::size_t i = 0; i < got.size(); ++i) {
            if (has_line(got[i].text, "READY=1")) return i;
        }
        return std::nullopt;
    };
    ASSERT_TRUE(collect_until([&] { return ready_index().has_value(); }, 30s)) << d.log();
    const Datagram ready = got[*ready_index()];
    EXPECT_NE(ready.text.find("STATUS="), std::string::npos) << ready.text;
    EXPECT_NE(ready.text.find("camera sim (simulated)"), std::string::npos) << ready.text;

    // Pings after READY: enough to see the cadence, none further apart than the watchdog allows.
    auto pings_after_ready = [&] {
        std::vector<Clock::time_point> pings;
        for (std::size_t i = *ready_index() + 1; i < got.size(); ++i) {
            if (has_line(got[i].text, "WATCHDOG=1")) pings.push_back(got[i].at);
        }
        return pings;
    };
    constexpr std::size_t kPings = 4;
    ASSERT_TRUE(collect_until([&] { return pings_after_ready().size() >= kPings; }, 20s)) << d.log();
    const auto pings = pings_after_ready();
    for (std::size_t i = 1; i < pings.size(); ++i) {
        EXPECT_LT(pings[i] - pings[i - 1], kWatchdog) << "ping " << i << " came later than WatchdogSec";
    }
    // About one ping per half period, not a busy loop: at most twice the expected count (the
    // loop pings once more whenever it wakes to plan).
    const double span_s = std::chrono::duration<double>(pings.back() - pings.front()).count();
    const double interval_s = 0.5 * std::chrono::duration<double>(kWatchdog).count();
    EXPECT_LE(static_cast<double>(pings.size() - 1), 2.0 * span_s / interval_s + 2.0) << span_s;
    bool sleeping_status = false;
    for (const auto& m : got) sleeping_status |= m.text.find("STATUS=sleeping until ") != std::string::npos;
    EXPECT_TRUE(sleeping_status) << "no STATUS= says the loop sleeps until dawn";

    d.signal(SIGTERM);
    const auto stopping = [&] {
        for (const auto& m : got) {
            if (has_line(m.text, "STOPPING=1")) return true;
        }
        return false;
    };
    EXPECT_TRUE(collect_until(stopping, 10s)) << d.log();
    EXPECT_EQ(d.wait_exit(10s).value_or(-1), 0) << d.log();
}

bool is_executable(const fs::path& p) { return ::access(p.c_str(), X_OK) == 0 && fs::is_regular_file(p); }

TEST(Install, CmakeInstallPutsEverythingWhereTheReadmeSays) {
    TempDir dir("install");
    const fs::path prefix = dir.path / "prefix";
    const fs::path out = dir.path / "install.txt";
    const std::string cmd = "cmake --install '" + std::string(SKYPROBE_BINARY_DIR) + "' --prefix '" + prefix.string() +
                            "' > '" + out.string() + "' 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << read_text(out);

    EXPECT_TRUE(is_executable(prefix / "sbin" / "skyprobed")) << read_text(out);
    EXPECT_TRUE(is_executable(prefix / "bin" / "skyprobe")) << read_text(out);
    const fs::path unit = prefix / "lib" / "systemd" / "system" / "skyprobed.service";
    const fs::path sysusers = prefix / "lib" / "sysusers.d" / "skyprobe.conf";
    const fs::path udev = prefix / "lib" / "udev" / "rules.d" / "60-skyprobe-camera.rules";
    const fs::path example = prefix / "etc" / "skyprobe" / "skyprobed.example.json";
    const fs::path live = prefix / "etc" / "skyprobe" / "skyprobed.json";
    const fs::path doc = prefix / "share" / "doc" / "skyprobe" / "skyprobed.example.json";
    for (const auto& p : {unit, sysusers, udev, example, live, doc}) EXPECT_TRUE(fs::is_regular_file(p)) << p;
    // `skyprobe bench` loads its plot module from here (bench/harness/src/plot.cpp).
    EXPECT_TRUE(fs::is_regular_file(prefix / "lib" / "skyprobe" / "libskyprobe_plot.so")) << read_text(out);

    // The unit names this prefix's binary and config, with no template markers left.
    const std::string text = read_text(unit);
    EXPECT_NE(text.find("ExecStart=" + (prefix / "sbin" / "skyprobed").string() + " --config " + live.string()),
              std::string::npos)
        << text;
    EXPECT_NE(text.find("file://" + (prefix / "share" / "doc" / "skyprobe").string()), std::string::npos) << text;
    // (System-call sets such as @system-service are not markers: those are @NAME@.)
    EXPECT_FALSE(std::regex_search(text, std::regex("@[A-Z_]+@"))) << text;
    EXPECT_NE(read_text(sysusers).find("u       skyprobe"), std::string::npos);
    EXPECT_NE(read_text(udev).find("GROUP=\"plugdev\""), std::string::npos);
    const std::string source_example = read_text(fs::path(SKYPROBE_SOURCE_DIR) / "config" / "skyprobed.example.json");
    EXPECT_EQ(read_text(example), source_example);
    EXPECT_EQ(read_text(live), source_example);
    EXPECT_EQ(read_text(doc), source_example);

    // The installed daemon runs, and takes the installed example config as valid.
    EXPECT_EQ(std::system(("'" + (prefix / "sbin" / "skyprobed").string() + "' --help > /dev/null 2>&1").c_str()), 0);
    const std::string check = "'" + (prefix / "bin" / "skyprobe").string() + "' config check '" + live.string() +
                              "' > '" + (dir.path / "check.txt").string() + "' 2>&1";
    EXPECT_EQ(std::system(check.c_str()), 0) << read_text(dir.path / "check.txt");

    // A second install keeps the operator's edited live config.
    const std::string edited = source_example + "\n";
    write_text(live, edited);
    ASSERT_EQ(std::system(cmd.c_str()), 0) << read_text(out);
    EXPECT_EQ(read_text(live), edited);
    EXPECT_NE(read_text(out).find("Keeping: "), std::string::npos) << read_text(out);

    if (std::system("command -v systemd-analyze > /dev/null 2>&1") != 0) {
        GTEST_SKIP() << "systemd-analyze is not installed";
    }
    const fs::path verify = dir.path / "verify.txt";
    const int rc = std::system(
        ("systemd-analyze verify --man=no '" + unit.string() + "' > '" + verify.string() + "' 2>&1").c_str());
    const std::string output = read_text(verify);
    if (rc != 0 && (output.find("Failed to initialize manager") != std::string::npos ||
                    output.find("Failed to setup working directory") != std::string::npos ||
                    output.find("Operation not permitted") != std::string::npos)) {
        GTEST_SKIP() << "systemd-analyze cannot run its manager in this container: " << output;
    }
    EXPECT_EQ(rc, 0) << output;
    EXPECT_EQ(output.find("skyprobed.service:"), std::string::npos) << output;
}

// The unit's sandbox, as systemd itself scores it: `systemd-analyze security` at most 2.5 ("OK"),
// with what a USB camera and the API need still allowed.
TEST(SystemdUnit, SecurityExposureIsAtMostTwoPointFive) {
    TempDir dir("unitsecurity");
    std::string unit = read_text(fs::path(SKYPROBE_SOURCE_DIR) / "systemd/skyprobed.service.in");
    for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
             {"@SKYPROBED_PATH@", "/usr/sbin/skyprobed"},
             {"@SKYPROBE_CONFIG_FILE@", "/etc/skyprobe/skyprobed.json"},
             {"@SKYPROBE_DOC_DIR@", "/usr/share/doc/skyprobe"}}) {
        for (auto at = unit.find(from); at != std::string::npos; at = unit.find(from))
            unit.replace(at, from.size(), to);
    }
    const fs::path path = dir.path / "skyprobed.service";
    write_text(path, unit);
    const fs::path out = dir.path / "security.txt";
    const int rc = std::system(("systemd-analyze security --offline=true --no-pager '" + path.string() + "' > '" +
                                out.string() + "' 2>&1")
                                   .c_str());
    const std::string report = read_text(out);
    ASSERT_EQ(rc, 0) << report;
    const std::regex overall(R"(Overall exposure level for skyprobed\.service: ([0-9]+\.[0-9]+))");
    std::smatch m;
    ASSERT_TRUE(std::regex_search(report, m, overall)) << report;
    EXPECT_LE(std::stod(m[1].str()), 2.5) << report;
    // What the rig needs: the USB camera's device nodes and group, IPv4/IPv6 sockets for the API.
    for (const char* line : {"DeviceAllow=char-usb_device rw", "SupplementaryGroups=plugdev",
                             "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_NETLINK", "UMask=0027"}) {
        EXPECT_NE(unit.find(line), std::string::npos) << line;
    }
}

}  // namespace
}  // namespace skyprobe::daemon
