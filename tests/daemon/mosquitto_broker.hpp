// A real Mosquitto broker (Debian's `mosquitto`) started by a test on 127.0.0.1 at a free port,
// and a subscriber that collects what it receives with the retain flag, all bounded in time.
#pragma once

#include <mosquitto.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

namespace skyprobe::daemon::testing_support {

// A port nothing listens on right now (the kernel's pick for a socket bound to port 0).
inline int free_loopback_port() {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    socklen_t len = sizeof a;
    if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0)
        throw std::runtime_error("no free port");
    close(fd);
    return ntohs(a.sin_port);
}

inline bool port_accepts(int port) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    close(fd);
    return ok;
}

class MosquittoBroker {
public:
    // `extra_config` lines are appended (e.g. "allow_anonymous false" and a password_file).
    MosquittoBroker(const std::filesystem::path& dir, int port,
                    const std::string& extra_config = "allow_anonymous true\n")
        : port_(port) {
        const auto conf = dir / ("mosquitto-" + std::to_string(port) + ".conf");
        std::ofstream(conf) << "listener " << port << " 127.0.0.1\npersistence false\n" << extra_config;
        pid_ = fork();
        if (pid_ == 0) {
            const auto log = dir / ("mosquitto-" + std::to_string(port) + ".log");
            FILE* f = std::fopen(log.c_str(), "w");
            if (f) {
                dup2(fileno(f), STDOUT_FILENO);
                dup2(fileno(f), STDERR_FILENO);
            }
            execl("/usr/sbin/mosquitto", "mosquitto", "-c", conf.c_str(), static_cast<char*>(nullptr));
            _exit(127);
        }
        for (int i = 0; i < 200 && !port_accepts(port); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(25));
        if (!port_accepts(port)) throw std::runtime_error("mosquitto did not start on port " + std::to_string(port));
    }
    ~MosquittoBroker() {
        kill(pid_, SIGTERM);
        waitpid(pid_, nullptr, 0);
    }
    int port() const { return port_; }

private:
    int port_;
    pid_t pid_ = -1;
};

struct Received {
    std::string payload;
    bool retained = false;
};

// Subscribes to `#` (and homeassistant/#) and keeps the last message of each topic.
class Subscriber {
public:
    explicit Subscriber(int port) {
        mosquitto_lib_init();
        mosq_ = mosquitto_new(nullptr, true, this);
        mosquitto_message_callback_set(mosq_, [](mosquitto*, void* self, const mosquitto_message* m) {
            auto* s = static_cast<Subscriber*>(self);
            std::lock_guard lock(s->mutex_);
            s->messages_[m->topic] = Received{
                std::string(static_cast<const char*>(m->payload), static_cast<std::size_t>(m->payloadlen)), m->retain};
        });
        if (mosquitto_connect(mosq_, "127.0.0.1", port, 10) != MOSQ_ERR_SUCCESS)
            throw std::runtime_error("subscriber: cannot connect");
        mosquitto_subscribe(mosq_, nullptr, "#", 1);
        mosquitto_loop_start(mosq_);
    }
    ~Subscriber() {
        mosquitto_disconnect(mosq_);
        mosquitto_loop_stop(mosq_, true);
        mosquitto_destroy(mosq_);
    }
    std::map<std::string, Received> messages() const {
        std::lock_guard lock(mutex_);
        return messages_;
    }
    // Waits (bounded) until `topic` has arrived.
    std::optional<Received> wait_for(const std::string& topic, std::chrono::milliseconds timeout) const {
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        while (std::chrono::steady_clock::now() < deadline) {
            {
                std::lock_guard lock(mutex_);
                if (auto it = messages_.find(topic); it != messages_.end()) return it->second;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
        return std::nullopt;
    }

private:
    mosquitto* mosq_ = nullptr;
    mutable std::mutex mutex_;
    std::map<std::string, Received> messages_;
};

}  // namespace skyprobe::daemon::testing_support
