// The PTP/IP emulator's wire code on whatever bytes an initiator sends: each input is written
// as-is to a fresh command connection of an emulator on 127.0.0.1, which must answer and end the
// connection when the input ends (never hang, never touch memory it does not own). The seeds
// are well-formed sessions (tests/fuzz/make_seeds.cpp), so mutations reach every operation.
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include <spdlog/spdlog.h>

#include "skyprobe/capture/ptpip_emulator.hpp"

namespace {

skyprobe::emulator::PtpIpEmulator& emulator() {
    static skyprobe::emulator::PtpIpEmulator* instance = [] {
        spdlog::set_level(spdlog::level::off);
        skyprobe::emulator::EmulatorOptions options;
        options.real_seconds_per_exposure_second = 0.0;  // captures render at once
        auto* e = new skyprobe::emulator::PtpIpEmulator(options, skyprobe::emulator::test_pattern_source({}));
        e->start();
        return e;
    }();
    return *instance;
}

int connect_to(std::uint16_t port) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
        std::perror("fuzz_ptpip: connect");
        std::abort();
    }
    return fd;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const int fd = connect_to(emulator().port());
    std::size_t sent = 0;
    while (sent < size) {
        const ssize_t n = ::send(fd, data + sent, size - sent, MSG_NOSIGNAL);
        if (n < 0 && errno == EINTR) continue;  // libFuzzer's -timeout alarm
        if (n <= 0) break;  // the emulator ended the connection early: that is an answer
        sent += static_cast<std::size_t>(n);
    }
    ::shutdown(fd, SHUT_WR);
    // The emulator must close its side once the input is spent: read until it does, at most 5 s.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    char buffer[65536];
    while (true) {
        const auto left_ms =
            std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
        pollfd p{fd, POLLIN, 0};
        const int ready = left_ms > 0 ? ::poll(&p, 1, static_cast<int>(left_ms)) : 0;
        if (ready < 0 && errno == EINTR) continue;
        if (ready <= 0) {
            std::fprintf(stderr, "fuzz_ptpip: the emulator kept the connection open 5 s after the input ended\n");
            std::abort();
        }
        const ssize_t n = ::recv(fd, buffer, sizeof buffer, 0);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
    }
    ::close(fd);
    return 0;
}
