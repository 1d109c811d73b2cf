// The HTTP API (cpp-httplib): JSON under /api/v1, /healthz, /metrics, downloads with ETag,
// Last-Modified, If-None-Match and Range. A bounded thread pool, read/write timeouts and a payload
// limit keep clients from stalling capture; files are streamed from the archive, never loaded whole.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>

namespace httplib {
class Server;
}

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
    // Accepted connections waiting for a free worker. Beyond this a connection gets a quick 503
    // "overloaded" on the accept thread, and while it does the kernel's listen backlog holds the rest.
    std::size_t max_queued_connections = 32;
    // How long an idle (kept-alive or not yet talking) connection may hold a worker.
    int keep_alive_timeout_s = 5;
};

// The accepted-connection queue, shared by HttpApi and httplib's task queue (which httplib owns).
struct ConnectionQueue {
    std::size_t max_queued = 32;
    std::size_t workers = 0;
    std::atomic<std::size_t> queued{0};
    std::atomic<std::size_t> busy{0};
    std::atomic<std::uint64_t> shed{0};
    // The accept thread while it answers a connection beyond the bound with a 503.
    std::atomic<std::thread::id> shedding_thread{};
};

struct ConnectionQueueStats {
    std::size_t workers = 0;
    std::size_t max_queued = 0;
    std::size_t busy = 0;    // workers serving a connection
    std::size_t queued = 0;  // accepted connections waiting for a worker
    std::uint64_t shed = 0;  // connections answered 503 because the queue was full
};

class DownloadThrottle;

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
    std::unique_ptr<httplib::Server> server_;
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
