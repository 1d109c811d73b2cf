// SIGTERM/SIGINT/SIGHUP delivered through a signalfd: the signals are blocked in every thread
// (construct this before starting any) and read synchronously, so no work runs in a handler.
#pragma once

#include <chrono>

namespace skyprobe::daemon {

class SignalReader {
public:
    SignalReader();  // throws std::system_error
    ~SignalReader();
    SignalReader(const SignalReader&) = delete;
    SignalReader& operator=(const SignalReader&) = delete;
    // The next signal number, or 0 when none arrived within `timeout`.
    int wait(std::chrono::milliseconds timeout);

private:
    int fd_ = -1;
};

}  // namespace skyprobe::daemon
