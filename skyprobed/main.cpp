// skyprobed: the observatory daemon. Wires the config, the service (capture loop + HTTP API)
// and the signals together; all the work lives in skyprobe_daemon.
#include <signal.h>

#include <cstdio>

#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "skyprobe/config/config.hpp"
#include "skyprobe/daemon/logging.hpp"
#include "skyprobe/daemon/service.hpp"
#include "skyprobe/daemon/signals.hpp"
#include "skyprobe/base/options.hpp"
#include "skyprobe/version.hpp"

namespace {

// sysexits.h: EX_USAGE for a bad command line, EX_CONFIG for a bad config (the unit does not
// restart on it: RestartPreventExitStatus=78).
constexpr int kExitUsage = 64;
constexpr int kExitConfig = 78;
constexpr int kExitFailure = 1;

constexpr const char* kUsage =
    "usage: skyprobed [--config FILE] [--data-dir DIR] [--listen HOST:PORT] [--camera sim|gphoto2]\n"
    "                 [--clock-speed X] [--clock-start ISO8601]\n"
    "  --config FILE        the JSON config (see config/skyprobed.example.json); without it: defaults\n"
    "                       and the simulated camera\n"
    "  --data-dir DIR       storage.data_dir: where probes and the catalog live\n"
    "  --listen HOST:PORT   http.listen (default 127.0.0.1:8080; 0.0.0.0:8080 opens it to the LAN)\n"
    "  --camera sim|gphoto2 camera.backend\n"
    "  --clock-speed X      clock.speed, simulator only: run X times faster than real time\n"
    "  --clock-start T      clock.start, simulator only: the simulated clock's start (ISO-8601 with zone)\n"
    "  --help, --version    this text; the version and git revision of this build\n"
    "Signals: SIGTERM/SIGINT stop, SIGHUP reloads the config file.\n";

skyprobe::DaemonConfig build_config(const skyprobe::cli::Options& opts) {
    skyprobe::DaemonConfig config;
    if (auto file = opts.get("--config")) {
        config = skyprobe::load_config(*file);
    } else {
        spdlog::info("event=config_defaults note=\"no --config: defaults (site 0N 0E, UTC) on the simulated camera\"");
    }
    skyprobe::ConfigOverrides o;
    o.data_dir = opts.get("--data-dir");
    o.listen = opts.get("--listen");
    o.camera = opts.get("--camera");
    if (opts.has("--clock-speed")) o.clock_speed = opts.number("--clock-speed", 1.0);
    o.clock_start = opts.get("--clock-start");
    return skyprobe::apply_overrides(config, o);
}

}  // namespace

int main(int argc, char** argv) {
    skyprobe::daemon::configure_logging("info", "text");
    std::optional<skyprobe::daemon::SignalReader> signals;
    try {
        signals.emplace();
    } catch (const std::exception& e) {
        spdlog::critical("event=fatal reason=\"cannot set up signal handling: {}\"", e.what());
        return kExitFailure;
    }
    const std::vector<std::string> args(argv + 1, argv + argc);
    std::optional<skyprobe::cli::Options> opts;
    try {
        opts.emplace(args,
                     std::set<std::string>{"--config", "--data-dir", "--listen", "--camera", "--clock-speed",
                                           "--clock-start"},
                     std::set<std::string>{"--help", "--version"});
        if (!opts->positional().empty()) {
            throw skyprobe::cli::UsageError("unexpected argument '" + opts->positional().front() + "'");
        }
    } catch (const skyprobe::cli::UsageError& e) {
        spdlog::error("event=usage_error reason=\"{}\"", e.what());
        std::fputs(kUsage, stderr);
        return kExitUsage;
    }
    // Asked for by a person, before the daemon runs: plain text on stdout, not log lines.
    if (opts->flag("--help")) {
        std::fputs(kUsage, stdout);
        return 0;
    }
    if (opts->flag("--version")) {
        std::printf("skyprobed %s (git %s)\n", skyprobe::kVersion, skyprobe::kGitRevision);
        return 0;
    }

    skyprobe::DaemonConfig config;
    try {
        config = build_config(*opts);
        skyprobe::daemon::configure_logging(config.logging.level, config.logging.format);
    } catch (const skyprobe::ConfigError& e) {
        for (const auto& line : e.lines()) spdlog::error("event=config_error source={} problem=\"{}\"", e.source(), line);
        return kExitConfig;
    } catch (const skyprobe::cli::UsageError& e) {
        spdlog::error("event=usage_error reason=\"{}\"", e.what());
        return kExitUsage;
    } catch (const std::exception& e) {
        spdlog::error("event=config_error reason=\"{}\"", e.what());
        return kExitConfig;
    }

    try {
        skyprobe::daemon::ServiceOptions service_options;
        service_options.config = config;
        if (auto file = opts->get("--config")) service_options.config_file = *file;
        skyprobe::daemon::Service service(std::move(service_options));
        service.start();
        spdlog::info("event=open_in_browser url={}/", service.base_url());
        while (true) {
            const int sig = signals->wait(std::chrono::milliseconds(1000));
            if (sig == SIGHUP) {
                spdlog::info("event=signal signal=SIGHUP action=reload");
                service.reload();
            } else if (sig == SIGTERM || sig == SIGINT) {
                spdlog::info("event=signal signal={} action=stop", sig == SIGTERM ? "SIGTERM" : "SIGINT");
                break;
            }
        }
        service.stop();
    } catch (const skyprobe::ConfigError& e) {
        for (const auto& line : e.lines()) spdlog::error("event=config_error source={} problem=\"{}\"", e.source(), line);
        return kExitConfig;
    } catch (const std::exception& e) {
        spdlog::critical("event=fatal reason=\"{}\"", e.what());
        return kExitFailure;
    }
    return 0;
}
