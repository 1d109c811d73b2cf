// sd_notify for Type=notify: READY, STATUS, WATCHDOG, STOPPING. Outside systemd (no
// $NOTIFY_SOCKET) every call is a cheap no-op.
#pragma once

#include <chrono>
#include <optional>
#include <string>

namespace skyprobe::daemon {

class SystemdNotifier {
public:
    SystemdNotifier();
    bool active() const { return active_; }
    // The interval to ping at (half of WatchdogSec), when the unit has a watchdog for this process.
    std::optional<std::chrono::microseconds> watchdog_interval() const { return watchdog_interval_; }
    void ready(const std::string& status) const;
    void status(const std::string& status) const;
    void watchdog() const;
    void stopping() const;

private:
    bool active_ = false;
    std::optional<std::chrono::microseconds> watchdog_interval_;
    void send(const std::string& message) const;
};

}  // namespace skyprobe::daemon
