// Shared helpers for the daemon's end-to-end tests: temporary data directories, configs on the
// simulator, a skyprobed subprocess, and waiting with a deadline.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/config/config.hpp"

namespace skyprobe::daemon::testing_support {

namespace fs = std::filesystem;

inline fs::path make_temp_dir(const std::string& tag) {
    std::random_device rd;
    const fs::path dir = fs::temp_directory_path() / ("skyprobe-daemon-" + tag + "-" + std::to_string(getpid()) + "-" +
                                                     std::to_string(rd()));
    fs::create_directories(dir);
    return dir;
}

struct TempDir {
    fs::path path;
    explicit TempDir(const std::string& tag) : path(make_temp_dir(tag)) {}
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

inline Site test_site() { return Site{47.3769, 8.5417, 408.0}; }

// The civil dawn (-6°) of 2026-06-21 at the test site.
inline UtcTime test_sunrise() {
    const auto t = next_sun_crossing(test_site(), parse_iso8601("2026-06-21T00:00:00Z"), -6.0, true);
    if (!t) throw std::runtime_error("no sunrise at the test site");
    return *t;
}

// The simulator at 300 x 200 px (small frames keep each probe's CPU, and so the suite, short:
// what these tests prove does not depend on the frame size) and modern timings, starting `lead`
// before civil dawn, 600x.
inline DaemonConfig simulator_config(const fs::path& data_dir, std::chrono::seconds lead = std::chrono::seconds(120),
                                     double speed = 600.0) {
    DaemonConfig c;
    c.site.site = test_site();
    c.site.time_zone = "Europe/Zurich";
    c.camera.backend = "sim";
    c.camera.simulator.width_px = 300;
    c.camera.simulator.height_px = 200;
    c.camera.simulator.timing = "modern";
    c.camera.simulator.scene = "scattered";
    c.schedule.interval_s = 60.0;
    c.clock.speed = speed;
    c.clock.start = test_sunrise() - lead;
    c.storage.data_dir = data_dir;
    c.storage.min_free_bytes = 1;  // the test machine's disk is not what these tests are about
    c.http.listen = "127.0.0.1:0";
    c.logging.level = "info";
    return c;
}

// A clear simulated morning, the sun three hours past civil dawn, on the 600x clock.
inline DaemonConfig clear_morning_config(const fs::path& data_dir, const std::string& scene = "clear") {
    DaemonConfig c = simulator_config(data_dir);
    c.camera.simulator.scene = scene;
    c.clock.start = test_sunrise() + std::chrono::hours(3);
    return c;
}

inline void write_text(const fs::path& path, const std::string& text) {
    std::ofstream out(path);
    out << text;
}

inline std::string read_text(const fs::path& path) {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

// Polls `done` until it is true or `timeout` (real time) passes.
inline bool wait_for(const std::function<bool()>& done, std::chrono::milliseconds timeout,
                     std::chrono::milliseconds step = std::chrono::milliseconds(20)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
        if (done()) return true;
        std::this_thread::sleep_for(step);
    }
    return done();
}

inline fs::path skyprobed_path() { return fs::path(SKYPROBE_BINARY_DIR) / "bin" / "skyprobed"; }

// skyprobed as a child process, its stderr (the log) in a file; `env` adds NAME=VALUE entries to
// the inherited environment.
class Daemon {
public:
    Daemon(const std::vector<std::string>& args, const fs::path& log, const std::vector<std::string>& env = {},
           const fs::path& program = skyprobed_path())
        : log_(log) {
        std::vector<std::string> env_storage;
        for (char** e = environ; *e; ++e) env_storage.emplace_back(*e);
        env_storage.insert(env_storage.end(), env.begin(), env.end());
        std::vector<std::string> argv_storage{program.string()};
        argv_storage.insert(argv_storage.end(), args.begin(), args.end());
        pid_ = fork();
        if (pid_ == 0) {
            FILE* f = std::fopen(log.c_str(), "w");
            if (f) {
                dup2(fileno(f), STDERR_FILENO);
                dup2(fileno(f), STDOUT_FILENO);
            }
            std::vector<char*> argv;
            for (auto& a : argv_storage) argv.push_back(a.data());
            argv.push_back(nullptr);
            std::vector<char*> envp;
            for (auto& e : env_storage) envp.push_back(e.data());
            envp.push_back(nullptr);
            execve(argv[0], argv.data(), envp.data());
            _exit(127);
        }
    }
    ~Daemon() {
        if (pid_ > 0 && !exited_) {
            kill(pid_, SIGKILL);
            waitpid(pid_, nullptr, 0);
        }
    }
    pid_t pid() const { return pid_; }
    void signal(int sig) const { kill(pid_, sig); }
    // The exit status (or 128 + signal), empty when it did not exit within `timeout`.
    std::optional<int> wait_exit(std::chrono::milliseconds timeout) {
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        while (true) {
            int status = 0;
            const pid_t r = waitpid(pid_, &status, WNOHANG);
            if (r == pid_) {
                exited_ = true;
                return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
            }
            if (std::chrono::steady_clock::now() > deadline) return std::nullopt;
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
    }
    std::string log() const { return read_text(log_); }
    // The port from "event=http_listening url=http://127.0.0.1:PORT/...".
    std::optional<int> port() const {
        std::smatch m;
        const std::string text = log();
        static const std::regex re(R"(event=http_listening url=http://127\.0\.0\.1:(\d+)/)");
        if (std::regex_search(text, m, re)) return std::stoi(m[1]);
        return std::nullopt;
    }

private:
    fs::path log_;
    pid_t pid_ = -1;
    bool exited_ = false;
};

}  // namespace skyprobe::daemon::testing_support
