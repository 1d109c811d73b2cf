// SIGTERM/SIGINT/SIGHUP through a self-pipe: the handler only write()s the signal number
// (async-signal-safe), and the main thread reads it synchronously, so no work runs in a handler.
// A self-pipe rather than signalfd because libraries (OpenMP, OpenImageIO) may start threads
// before main(), and signalfd only works when every thread blocks the signals.
#pragma once

#include <chrono>

namespace skyprobe::daemon {

class SignalReader {
public:
    SignalReader();  // throws std::system_error; only one may exist at a time
    ~SignalReader();  // restores the default dispositions
    SignalReader(const SignalReader&) = delete;
    SignalReader& operator=(const SignalReader&) = delete;
    // The next signal number, or 0 when none arrived within `timeout`.
    int wait(std::chrono::milliseconds timeout);
};

}  // namespace skyprobe::daemon
