// The HTTP API (cpp-httplib): JSON under /api/v1, /healthz, /metrics, downloads with ETag,
// Last-Modified, If-None-Match and Range. A bounded thread pool, read/write timeouts and a payload
// limit keep clients from stalling capture; files are streamed from the archive, never loaded whole.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>

namespace skyprobe::daemon {

class Service;

struct HttpOptions {
    std::string host = "127.0.0.1";
    int port = 8080;  // 0 picks a free port
    int threads = 4;
    int read_timeout_s = 5;
    int write_timeout_s = 10;
    std::size_t max_payload_bytes = 64 * 1024;
    // Serving files must never delay a probe: the HTTP threads (workers and the accept loop) run
    // this much nicer than the capture loop (0: the same priority; raising nice needs no
    // privilege), and downloads together are capped at this rate (0: no cap).
    int worker_nice = 10;
    std::uint64_t download_bytes_per_s = 0;
    // Requests (heads complete) waiting for a free worker. Beyond this a request gets a quick 503
    // "overloaded" from the gate thread (http_gate.hpp).
    std::size_t max_queued_connections = 32;
    // Open connections in all. A connection still sending its request head waits in the gate,
    // not on a worker; when the bound is reached the one waiting longest is closed (408).
    std::size_t max_connections = 512;
    // A request line and headers, together, at most this; beyond: 431.
    std::size_t max_header_bytes = 16 * 1024;
    // A request head must be complete this long after the connection opens (or, kept alive,
    // after its first byte); beyond: 408. The body: read_timeout_s after the head.
    int header_timeout_s = 10;
    // How long an idle kept-alive connection stays open.
    int keep_alive_timeout_s = 5;
};

// The accepted-connection queue, shared by HttpApi and httplib's task queue (which httplib owns).
struct ConnectionQueue {
    std::size_t max_queued = 32;
    std::size_t workers = 0;
    std::atomic<std::size_t> queued{0};
    std::atomic<std::size_t> busy{0};
    std::atomic<std::uint64_t> shed{0};
    std::atomic<std::size_t> waiting{0};     // connections whose request head has not arrived
    std::atomic<std::uint64_t> evicted{0};   // closed to make room for a new connection
};

struct ConnectionQueueStats {
    std::size_t workers = 0;
    std::size_t max_queued = 0;
    std::size_t busy = 0;    // workers serving a connection
    std::size_t queued = 0;  // accepted connections waiting for a worker
    std::uint64_t shed = 0;  // connections answered 503 because the queue was full
    std::size_t waiting = 0;     // connections still sending their request head (in the gate)
    std::uint64_t evicted = 0;   // slow connections closed to let a new one in
};

class DownloadThrottle;
class GatedServer;

class HttpApi {
public:
    HttpApi(Service& service, HttpOptions options);
    ~HttpApi();
    // Binds (throws std::runtime_error naming the address when it cannot) and serves on a thread.
    void start();
    void stop();
    int port() const { return port_; }
    const std::string& host() const { return options_.host; }
    ConnectionQueueStats connection_stats() const;

private:
    void install_routes();
    Service& service_;
    HttpOptions options_;
    std::shared_ptr<DownloadThrottle> throttle_;
    std::shared_ptr<ConnectionQueue> queue_;
    std::unique_ptr<GatedServer> server_;
    std::thread thread_;
    int port_ = 0;
};

// Sets the calling thread's nice value to the process's (the main thread's) plus `increment`
// (Linux: nice is per thread), so calling it again or from a thread started by a lowered thread
// does not compound. Returns false, with errno set, when the system refuses.
bool lower_current_thread_priority(int increment);

// Constant-time comparison of a bearer token (no early exit on the first differing byte).
bool tokens_equal(const std::string& a, const std::string& b);
// RFC 7231 IMF-fixdate, e.g. "Sun, 13 Dec 2026 10:15:00 GMT".
std::string http_date(std::int64_t unix_seconds);

}  // namespace skyprobe::daemon
