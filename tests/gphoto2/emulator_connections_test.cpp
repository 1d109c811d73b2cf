// An initiator that connects and disconnects again and again (a daemon whose camera reconnects
// for days) leaves the emulator no dead connection threads: each finished one is joined, so its
// stack is given back.
#include <malloc.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "skyprobe/capture/ptpip_emulator.hpp"
#include "skyprobe/capture/ptpip_wire.hpp"

namespace skyprobe {
namespace {

namespace ptp = emulator::ptp;

// The process's mapped address space, kB (a thread's stack stays mapped until it is joined).
long vm_size_kb() {
    std::ifstream status("/proc/self/status");
    std::string key;
    while (status >> key) {
        if (key == "VmSize:") {
            long kb = 0;
            status >> kb;
            return kb;
        }
    }
    return -1;
}

// One command connection: InitCommandRequest, the ack read back, then closed.
void connect_once(std::uint16_t port) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    ASSERT_GE(fd, 0);
    timeval five_s{5, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &five_s, sizeof five_s);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
    ptp::Writer req;
    for (int i = 0; i < 16; ++i) req.u8(static_cast<std::uint8_t>(i));
    req.ucs2z("reconnecting host").u32(0x00010000);
    const auto packet = ptp::packet(ptp::kInitCommandRequest, req.data());
    ASSERT_EQ(::send(fd, packet.data(), packet.size(), MSG_NOSIGNAL), static_cast<ssize_t>(packet.size()));
    std::uint8_t header[ptp::kHeaderBytes];
    ASSERT_EQ(::recv(fd, header, sizeof header, MSG_WAITALL), static_cast<ssize_t>(sizeof header));
    ::close(fd);
}

TEST(EmulatorConnections, FinishedConnectionThreadsAreJoined) {
    // Threads that meet in malloc get an arena each, 64 MB of address space apiece up to eight per
    // core: on a loaded machine they would swamp the stacks this measures. One arena keeps the
    // measure to the stacks.
    ::mallopt(M_ARENA_MAX, 1);
    emulator::EmulatorOptions options;
    options.real_seconds_per_exposure_second = 0.0;
    emulator::PtpIpEmulator camera(options, emulator::test_pattern_source({}));
    camera.start();
    for (int i = 0; i < 20; ++i) connect_once(camera.port());  // warm up allocators and stack caches
    const long before_kb = vm_size_kb();
    constexpr int kConnections = 300;
    for (int i = 0; i < kConnections; ++i) connect_once(camera.port());
    const long after_kb = vm_size_kb();
    camera.stop();
    EXPECT_EQ(camera.stats().connections, 20 + kConnections);
    // An unjoined thread keeps its 8 MB stack mapped: 300 of them would add 2.4 GB. Joined, the
    // address space stays within a few stacks of where it was.
    EXPECT_LT(after_kb - before_kb, 256 * 1024) << "VmSize grew from " << before_kb << " to " << after_kb << " kB";
}

}  // namespace
}  // namespace skyprobe
