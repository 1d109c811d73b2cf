#include "skyprobe/daemon/signals.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <system_error>

namespace skyprobe::daemon {

namespace {

// The one piece of process-wide state: a signal handler can reach nothing else. Written once by
// the constructor before the handlers are installed, cleared by the destructor after removing them.
volatile sig_atomic_t g_write_fd = -1;
int g_read_fd = -1;

extern "C" void on_signal(int sig) {
    const int saved_errno = errno;
    const unsigned char byte = static_cast<unsigned char>(sig);
    if (g_write_fd >= 0) {
        [[maybe_unused]] const ssize_t n = ::write(g_write_fd, &byte, 1);
    }
    errno = saved_errno;
}

constexpr int kSignals[] = {SIGTERM, SIGINT, SIGHUP};

}  // namespace

SignalReader::SignalReader() {
    if (g_read_fd >= 0) throw std::system_error(EBUSY, std::generic_category(), "SignalReader already exists");
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) throw std::system_error(errno, std::generic_category(), "pipe2");
    g_read_fd = fds[0];
    g_write_fd = fds[1];
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    for (int sig : kSignals) {
        if (::sigaction(sig, &sa, nullptr) != 0) throw std::system_error(errno, std::generic_category(), "sigaction");
    }
    // Signals blocked by an ancestor would never reach the handler.
    sigset_t set;
    sigemptyset(&set);
    for (int sig : kSignals) sigaddset(&set, sig);
    pthread_sigmask(SIG_UNBLOCK, &set, nullptr);
}

SignalReader::~SignalReader() {
    struct sigaction sa {};
    sa.sa_handler = SIG_DFL;
    sigemptyset(&sa.sa_mask);
    for (int sig : kSignals) ::sigaction(sig, &sa, nullptr);
    const int write_fd = g_write_fd;
    g_write_fd = -1;
    ::close(write_fd);
    ::close(g_read_fd);
    g_read_fd = -1;
}

int SignalReader::wait(std::chrono::milliseconds timeout) {
    pollfd p{g_read_fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return 0;
    unsigned char byte = 0;
    if (::read(g_read_fd, &byte, 1) != 1) return 0;
    return byte;
}

}  // namespace skyprobe::daemon
