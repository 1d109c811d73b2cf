// The HTTP server's connection handling, in front of cpp-httplib's request parser. httplib 0.11.4
// (Debian 12) reads a request on a worker thread with a per-recv timeout only: a client sending a
// header byte every few seconds holds a worker for ever (slowloris), and a request line or header
// is buffered whole before its length is checked. Here one gate thread holds every connection
// until its request (request line, headers and any body) has arrived complete, within byte caps
// and a deadline, and only then hands it to a worker, whose stream lets httplib read exactly that.
// Slow clients cost a socket and at most max_header_bytes + max_body_bytes, never a worker; a
// worker only ever parses a request that is already here.
#pragma once

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "skyprobe/daemon/http_api.hpp"

namespace skyprobe::daemon {

// A kept-alive connection is closed after this many requests.
inline constexpr std::size_t kMaxRequestsPerConnection = 1000;

// One client connection between requests: its socket, bytes received but not yet parsed, and
// the moment its next request head must be complete.
struct GateConnection {
    int fd = -1;
    std::string received;
    std::size_t consumed = 0;  // bytes of `received` the parser has read (0 while in the gate)
    std::size_t requests = 0;
    std::size_t discarded = 0;  // bytes of a refused body read and dropped
    bool idle = false;          // between requests on a kept-alive connection (may close without a word)
    std::chrono::steady_clock::time_point admitted{};
    std::chrono::steady_clock::time_point deadline{};
    std::string remote_ip;
    int remote_port = 0;
    ~GateConnection();
};

// Where a request head ends (after its blank line) in `bytes`, or 0 when it is not complete.
std::size_t request_head_length(const std::string& bytes);

// A request as the gate frames it before any worker sees it: the head's length, the body's
// (Content-Length), and the status it is refused with, if any: 411 for a chunked body (no
// endpoint takes one, and its end cannot be known in advance), 400 for a missing, repeated or
// malformed Content-Length value, 413 beyond max_body_bytes.
struct RequestFrame {
    std::size_t head_bytes = 0;  // 0: the head is not complete
    std::uint64_t body_bytes = 0;
    int refuse_status = 0;
};
RequestFrame frame_request(const std::string& received, std::size_t max_body_bytes);

// A body too large is read and dropped up to this, so its 413 reaches the client.
inline constexpr std::size_t kMaxDiscardedBytes = 16u << 20;

// A whole HTTP/1.1 answer with a JSON error body and Connection: close, for the gate's own
// refusals (408, 431, 503) that never reach httplib.
std::string gate_error_answer(int status, const std::string& code, const std::string& message);

class GatedServer final : public httplib::Server {
public:
    // `on_answer` counts the gate's own answers (status) like httplib's logger counts the rest.
    GatedServer(HttpOptions options, std::shared_ptr<ConnectionQueue> stats, std::function<void(int)> on_answer);
    ~GatedServer() override;
    GatedServer(const GatedServer&) = delete;
    GatedServer& operator=(const GatedServer&) = delete;
    // Starts the gate thread and the workers; call before listen_after_bind().
    void start_gate();
    // Closes every connection and joins the threads; after Server::stop().
    void stop_gate();

private:
    bool process_and_close_socket(socket_t sock) override;
    void gate_loop();
    void admit(std::unique_ptr<GateConnection> c);
    void receive(GateConnection& c);
    // Dispatches or refuses `c` when its request is complete, refused or out of time (false:
    // `c` is gone); true: it keeps waiting.
    bool settle(std::unique_ptr<GateConnection>& c, std::chrono::steady_clock::time_point now);
    void dispatch(std::unique_ptr<GateConnection> c);
    void refuse(std::unique_ptr<GateConnection> c, int status, const std::string& code, const std::string& message);
    void work();
    void serve(std::unique_ptr<GateConnection> c);
    void hand_back(std::unique_ptr<GateConnection> c);
    void wake();

    HttpOptions limits_;
    std::shared_ptr<ConnectionQueue> stats_;
    std::function<void(int)> on_answer_;
    int wake_fd_ = -1;

    std::mutex inbox_mutex_;
    std::vector<std::unique_ptr<GateConnection>> inbox_;    // new and returning connections
    std::vector<std::unique_ptr<GateConnection>> waiting_;  // the gate thread's own

    std::mutex jobs_mutex_;
    std::condition_variable jobs_cond_;
    std::deque<std::unique_ptr<GateConnection>> jobs_;
    std::atomic<bool> stopping_{false};

    std::thread gate_thread_;
    std::vector<std::thread> workers_;
};

}  // namespace skyprobe::daemon
