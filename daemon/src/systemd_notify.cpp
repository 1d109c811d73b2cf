#include "skyprobe/daemon/systemd_notify.hpp"

#include <cstdint>
#include <cstdlib>

#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

namespace skyprobe::daemon {

SystemdNotifier::SystemdNotifier() {
    const char* socket = std::getenv("NOTIFY_SOCKET");
    active_ = socket != nullptr && socket[0] != '\0';
    std::uint64_t usec = 0;
    if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) {
        watchdog_interval_ = std::chrono::microseconds(static_cast<std::int64_t>(usec / 2));
    }
}

void SystemdNotifier::send(const std::string& message) const {
    if (!active_) return;
    const int rc = sd_notify(0, message.c_str());
    if (rc < 0) spdlog::warn("event=sd_notify_failed errno={}", -rc);
}

namespace {
std::string one_line(std::string s) {
    for (char& c : s) {
        if (c == '\n' || c == '\r') c = ' ';
    }
    return s;
}
}  // namespace

void SystemdNotifier::ready(const std::string& status) const { send("READY=1\nSTATUS=" + one_line(status)); }
void SystemdNotifier::status(const std::string& status) const { send("STATUS=" + one_line(status)); }
void SystemdNotifier::watchdog() const {
    if (watchdog_interval_) send("WATCHDOG=1");
}
void SystemdNotifier::stopping() const { send("STOPPING=1\nSTATUS=stopping"); }

}  // namespace skyprobe::daemon
