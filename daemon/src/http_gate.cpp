#include "skyprobe/daemon/http_gate.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <string_view>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

namespace skyprobe::daemon {

namespace {

using Clock = std::chrono::steady_clock;

const char* reason_phrase(int status) {
    switch (status) {
        case 400:
            return "Bad Request";
        case 408:
            return "Request Timeout";
        case 411:
            return "Length Required";
        case 413:
            return "Payload Too Large";
        case 431:
            return "Request Header Fields Too Large";
        case 503:
            return "Service Unavailable";
        default:
            return "Error";
    }
}

int milliseconds_until(Clock::time_point t, Clock::time_point now) {
    if (t <= now) return 0;
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t - now).count() + 1;
    return static_cast<int>(std::min<std::int64_t>(ms, 1000));
}

// Waits until fd is readable (POLLIN) or writable (POLLOUT) or `deadline` passes.
bool wait_for_socket(int fd, short events, Clock::time_point deadline) {
    while (true) {
        const auto now = Clock::now();
        if (now >= deadline) return false;
        pollfd p{fd, events, 0};
        const int n = ::poll(&p, 1, milliseconds_until(deadline, now));
        if (n > 0) return true;
        if (n < 0 && errno != EINTR) return false;
    }
}

void remote_address(int fd, std::string& ip, int& port) {
    sockaddr_storage addr{};
    socklen_t len = sizeof addr;
    if (::getpeername(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return;
    char text[INET6_ADDRSTRLEN] = {};
    if (addr.ss_family == AF_INET) {
        const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
        ::inet_ntop(AF_INET, &a->sin_addr, text, sizeof text);
        port = ntohs(a->sin_port);
    } else if (addr.ss_family == AF_INET6) {
        const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
        ::inet_ntop(AF_INET6, &a->sin6_addr, text, sizeof text);
        port = ntohs(a->sin6_port);
    }
    ip = text;
}

// The stream httplib parses one request from: first the bytes the gate already received, then
// the socket, never more than `allowance` bytes (the head, then the body the limits allow), each
// read before the request's deadline. A request cannot make httplib buffer more than that.
class BoundedStream final : public httplib::Stream {
public:
    BoundedStream(GateConnection& c, const HttpOptions& limits, std::size_t head_bytes)
        : c_(c),
          limits_(limits),
          allowance_(head_bytes),
          deadline_(Clock::now() + std::chrono::seconds(limits.read_timeout_s)) {}

    // Lets the parser read a body of `bytes` more (capped at max_body_bytes).
    void allow_body(std::size_t bytes) { allowance_ += std::min(bytes, limits_.max_payload_bytes); }
    // A body was announced that will not be read whole: the connection cannot carry another request.
    void spoil() { spoiled_ = true; }
    bool spoiled() const { return spoiled_; }

    bool is_readable() const override {
        if (c_.consumed < c_.received.size()) return true;
        pollfd p{c_.fd, POLLIN, 0};
        return ::poll(&p, 1, 0) > 0;
    }
    bool is_writable() const override {
        return wait_for_socket(c_.fd, POLLOUT, Clock::now() + std::chrono::seconds(limits_.write_timeout_s));
    }
    ssize_t read(char* ptr, size_t size) override {
        const std::size_t n = std::min(size, allowance_);
        if (n == 0) return -1;
        if (c_.consumed < c_.received.size()) {
            const std::size_t k = std::min(n, c_.received.size() - c_.consumed);
            std::memcpy(ptr, c_.received.data() + c_.consumed, k);
            c_.consumed += k;
            allowance_ -= k;
            return static_cast<ssize_t>(k);
        }
        if (!wait_for_socket(c_.fd, POLLIN, deadline_)) {
            spoiled_ = true;
            return -1;
        }
        const ssize_t r = ::recv(c_.fd, ptr, n, 0);
        if (r > 0) allowance_ -= static_cast<std::size_t>(r);
        if (r <= 0) spoiled_ = true;
        return r;
    }
    ssize_t write(const char* ptr, size_t size) override {
        if (!is_writable()) return -1;
        return ::send(c_.fd, ptr, size, MSG_NOSIGNAL);
    }
    void get_remote_ip_and_port(std::string& ip, int& port) const override {
        ip = c_.remote_ip;
        port = c_.remote_port;
    }
    void get_local_ip_and_port(std::string& ip, int& port) const override {
        sockaddr_storage addr{};
        socklen_t len = sizeof addr;
        if (::getsockname(c_.fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return;
        char text[INET6_ADDRSTRLEN] = {};
        if (addr.ss_family == AF_INET) {
            const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
            ::inet_ntop(AF_INET, &a->sin_addr, text, sizeof text);
            port = ntohs(a->sin_port);
        }
        ip = text;
    }
    socket_t socket() const override { return c_.fd; }

private:
    GateConnection& c_;
    const HttpOptions& limits_;
    std::size_t allowance_;
    Clock::time_point deadline_;
    bool spoiled_ = false;
};

// Sends a small answer without blocking (it fits a fresh socket's send buffer), then closes
// after reading what the client already sent, so the close does not reset the answer away.
void answer_and_close(int fd, const std::string& answer) {
    (void)::send(fd, answer.data(), answer.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    ::shutdown(fd, SHUT_WR);
    char sink[4096];
    for (int i = 0; i < 16 && ::recv(fd, sink, sizeof sink, MSG_DONTWAIT) > 0; ++i) {
    }
}

}  // namespace

GateConnection::~GateConnection() {
    if (fd >= 0) ::close(fd);
}

std::size_t request_head_length(const std::string& bytes) {
    const auto end = bytes.find("\r\n\r\n");
    return end == std::string::npos ? 0 : end + 4;
}

RequestFrame frame_request(const std::string& received, std::size_t max_body_bytes) {
    RequestFrame f;
    f.head_bytes = request_head_length(received);
    if (f.head_bytes == 0) return f;
    int lengths = 0;
    // Header lines after the request line; names are case-insensitive (RFC 9110 §5.1).
    for (std::size_t at = received.find("\r\n") + 2; at + 2 < f.head_bytes;) {
        const std::size_t end = received.find("\r\n", at);
        const std::string_view line(received.data() + at, end - at);
        at = end + 2;
        const auto colon = line.find(':');
        if (colon == std::string_view::npos) continue;
        std::string name(line.substr(0, colon));
        std::transform(name.begin(), name.end(), name.begin(), [](unsigned char ch) { return std::tolower(ch); });
        std::string_view value = line.substr(colon + 1);
        while (!value.empty() && (value.front() == ' ' || value.front() == '\t')) value.remove_prefix(1);
        while (!value.empty() && (value.back() == ' ' || value.back() == '\t')) value.remove_suffix(1);
        if (name == "transfer-encoding") {
            f.refuse_status = 411;
        } else if (name == "content-length") {
            ++lengths;
            const auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), f.body_bytes);
            if (ec != std::errc{} || ptr != value.data() + value.size() || value.empty()) f.refuse_status = 400;
        }
    }
    if (lengths > 1) f.refuse_status = 400;
    if (f.refuse_status == 0 && f.body_bytes > max_body_bytes) f.refuse_status = 413;
    return f;
}

std::string gate_error_answer(int status, const std::string& code, const std::string& message) {
    const std::string body = nlohmann::json{{"error", {{"code", code}, {"message", message}}}}.dump(
        -1, ' ', false, nlohmann::json::error_handler_t::replace);
    std::string head = "HTTP/1.1 " + std::to_string(status) + " " + reason_phrase(status) +
                       "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
                       "\r\nConnection: close\r\n";
    if (status == 503) head += "Retry-After: 1\r\n";
    return head + "\r\n" + body;
}

GatedServer::GatedServer(HttpOptions limits, std::shared_ptr<ConnectionQueue> stats, std::function<void(int)> on_answer)
    : limits_(limits), stats_(std::move(stats)), on_answer_(std::move(on_answer)) {
    wake_fd_ = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
    if (wake_fd_ < 0) throw std::runtime_error(std::string("http: eventfd failed: ") + std::strerror(errno));
    // httplib hands each accepted socket to its task queue; this one runs process_and_close_socket
    // at once on the accept thread, which only passes the socket to the gate.
    struct Inline final : httplib::TaskQueue {
        void enqueue(std::function<void()> fn) override { fn(); }
        void shutdown() override {}
    };
    new_task_queue = [] { return new Inline(); };
}

GatedServer::~GatedServer() {
    stop_gate();
    if (wake_fd_ >= 0) ::close(wake_fd_);
}

void GatedServer::start_gate() {
    stats_->workers = static_cast<std::size_t>(limits_.threads);
    stats_->max_queued = limits_.max_queued_connections;
    gate_thread_ = std::thread([this] {
        lower_current_thread_priority(limits_.worker_nice);
        gate_loop();
    });
    for (std::size_t i = 0; i < static_cast<std::size_t>(limits_.threads); ++i) {
        workers_.emplace_back([this] {
            if (!lower_current_thread_priority(limits_.worker_nice)) {
                spdlog::warn("event=http_priority_unchanged reason=\"{}\"", std::strerror(errno));
            }
            work();
        });
    }
}

void GatedServer::stop_gate() {
    {
        std::lock_guard lock(jobs_mutex_);
        if (stopping_) return;
        stopping_ = true;
    }
    jobs_cond_.notify_all();
    wake();
    if (gate_thread_.joinable()) gate_thread_.join();
    for (auto& t : workers_)
        if (t.joinable()) t.join();
    std::lock_guard lock(inbox_mutex_);
    inbox_.clear();
}

void GatedServer::wake() {
    const std::uint64_t one = 1;
    (void)::write(wake_fd_, &one, sizeof one);
}

bool GatedServer::process_and_close_socket(socket_t sock) {
    auto c = std::make_unique<GateConnection>();
    c->fd = sock;
    c->admitted = Clock::now();
    c->deadline = c->admitted + std::chrono::seconds(limits_.header_timeout_s);
    remote_address(sock, c->remote_ip, c->remote_port);
    const int one = 1;
    ::setsockopt(sock, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    {
        std::lock_guard lock(inbox_mutex_);
        if (inbox_.size() < limits_.max_connections) {
            inbox_.push_back(std::move(c));
            c.reset();
        }
    }
    if (c) {
        refuse(std::move(c), 503, "overloaded", "too many new connections; retry shortly");
        return true;
    }
    wake();
    return true;
}

void GatedServer::refuse(std::unique_ptr<GateConnection> c, int status, const std::string& code,
                         const std::string& message) {
    answer_and_close(c->fd, gate_error_answer(status, code, message));
    if (on_answer_) on_answer_(status);
}

void GatedServer::admit(std::unique_ptr<GateConnection> c) {
    if (!settle(c, Clock::now())) return;
    const std::size_t open = waiting_.size() + stats_->queued.load() + stats_->busy.load();
    if (open >= limits_.max_connections && !waiting_.empty()) {
        // Full of connections still sending their requests: the one that has taken longest goes,
        // so slow clients cannot keep a quick one out.
        auto oldest = std::min_element(waiting_.begin(), waiting_.end(),
                                       [](const auto& a, const auto& b) { return a->admitted < b->admitted; });
        ++stats_->evicted;
        if ((*oldest)->idle || (*oldest)->received.empty()) {
            (*oldest).reset();
        } else {
            refuse(std::move(*oldest), 408, "request_timeout", "the request did not arrive in time");
        }
        waiting_.erase(oldest);
    } else if (open >= limits_.max_connections) {
        ++stats_->shed;
        refuse(std::move(c), 503, "overloaded", "too many open connections; retry shortly");
        return;
    }
    waiting_.push_back(std::move(c));
}

bool GatedServer::settle(std::unique_ptr<GateConnection>& c, Clock::time_point now) {
    const RequestFrame f = frame_request(c->received, limits_.max_payload_bytes);
    if (f.head_bytes > limits_.max_header_bytes ||
        (f.head_bytes == 0 && c->received.size() > limits_.max_header_bytes)) {
        refuse(std::move(c), 431, "request_header_too_large",
               "the request line and headers exceed " + std::to_string(limits_.max_header_bytes) + " bytes");
        return false;
    }
    if (f.refuse_status == 411) {
        refuse(std::move(c), 411, "length_required", "no endpoint takes a chunked body");
        return false;
    }
    if (f.refuse_status == 400) {
        refuse(std::move(c), 400, "bad_content_length", "Content-Length must be one decimal number");
        return false;
    }
    const std::uint64_t body_seen = c->received.size() - std::min(c->received.size(), f.head_bytes) + c->discarded;
    if (f.refuse_status == 413 && (body_seen >= f.body_bytes || c->deadline <= now)) {
        refuse(std::move(c), 413, "payload_too_large",
               "request body larger than " + std::to_string(limits_.max_payload_bytes) + " bytes");
        return false;
    }
    if (f.head_bytes > 0 && f.refuse_status == 0 && c->received.size() >= f.head_bytes + f.body_bytes) {
        dispatch(std::move(c));
        return false;
    }
    if (c->deadline <= now) {
        if (c->idle || c->received.empty()) {
            c.reset();
        } else {
            refuse(std::move(c), 408, "request_timeout",
                   "the request did not arrive within " + std::to_string(limits_.header_timeout_s) + " s");
        }
        return false;
    }
    return true;
}

void GatedServer::receive(GateConnection& c) {
    const RequestFrame f = frame_request(c.received, limits_.max_payload_bytes);
    char scratch[16 * 1024];
    ssize_t n = 0;
    if (f.refuse_status == 413) {
        // A body too large to take is read and dropped, so that the 413 reaches a client still
        // sending it (at most kMaxDiscardedBytes).
        n = ::recv(c.fd, scratch, sizeof scratch, MSG_DONTWAIT);
        if (n > 0) c.discarded += static_cast<std::size_t>(n);
        if (c.discarded >= kMaxDiscardedBytes) c.deadline = Clock::now();
    } else {
        // Up to the head's cap until the head is here, then up to the end of its body.
        const std::size_t want =
            f.head_bytes ? f.head_bytes + static_cast<std::size_t>(f.body_bytes) : limits_.max_header_bytes + 1;
        const std::size_t old = c.received.size();
        const std::size_t room = want > old ? want - old : 0;
        if (room == 0) return;
        c.received.resize(old + room);
        n = ::recv(c.fd, c.received.data() + old, room, MSG_DONTWAIT);
        c.received.resize(old + static_cast<std::size_t>(std::max<ssize_t>(n, 0)));
    }
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
        c.deadline = Clock::time_point::min();  // gone: closed on this pass
        c.idle = true;
        return;
    }
    if (n > 0 && c.idle) {
        c.idle = false;  // a kept-alive connection's next request has started
        c.deadline = Clock::now() + std::chrono::seconds(limits_.header_timeout_s);
    }
}

void GatedServer::gate_loop() {
    std::vector<pollfd> fds;
    while (!stopping_) {
        {
            std::vector<std::unique_ptr<GateConnection>> arrived;
            {
                std::lock_guard lock(inbox_mutex_);
                arrived.swap(inbox_);
            }
            for (auto& c : arrived) admit(std::move(c));
        }
        stats_->waiting = waiting_.size();
        auto now = Clock::now();
        int timeout_ms = 1000;
        fds.assign(1, pollfd{wake_fd_, POLLIN, 0});
        for (const auto& c : waiting_) {
            fds.push_back(pollfd{c->fd, POLLIN, 0});
            timeout_ms = std::min(timeout_ms, milliseconds_until(c->deadline, now));
        }
        const int n = ::poll(fds.data(), fds.size(), timeout_ms);
        if (n < 0 && errno != EINTR) {
            spdlog::error("event=http_gate_poll_failed reason=\"{}\"", std::strerror(errno));
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
            continue;
        }
        if (fds[0].revents & POLLIN) {
            std::uint64_t count = 0;
            (void)::read(wake_fd_, &count, sizeof count);
        }
        std::vector<std::unique_ptr<GateConnection>> still;
        still.reserve(waiting_.size());
        now = Clock::now();
        for (std::size_t i = 0; i < waiting_.size(); ++i) {
            auto& c = waiting_[i];
            if (fds[i + 1].revents & (POLLIN | POLLHUP | POLLERR)) receive(*c);
            if (settle(c, now)) still.push_back(std::move(c));
        }
        waiting_.swap(still);
    }
    waiting_.clear();
    stats_->waiting = 0;
}

void GatedServer::dispatch(std::unique_ptr<GateConnection> c) {
    {
        std::lock_guard lock(jobs_mutex_);
        if (jobs_.size() < limits_.max_queued_connections && !stopping_) {
            jobs_.push_back(std::move(c));
            stats_->queued = jobs_.size();
        }
    }
    if (!c) {
        jobs_cond_.notify_one();
        return;
    }
    const std::uint64_t shed = ++stats_->shed;
    spdlog::warn("event=http_overloaded max_queued={} busy={} shed_total={} answer=503", limits_.max_queued_connections,
                 stats_->busy.load(), shed);
    refuse(std::move(c), 503, "overloaded",
           "too many requests are waiting for the HTTP workers (" + std::to_string(limits_.max_queued_connections) +
               " queued); retry shortly");
}

void GatedServer::work() {
    while (true) {
        std::unique_ptr<GateConnection> c;
        {
            std::unique_lock lock(jobs_mutex_);
            jobs_cond_.wait(lock, [this] { return stopping_ || !jobs_.empty(); });
            if (jobs_.empty()) return;
            c = std::move(jobs_.front());
            jobs_.pop_front();
            stats_->queued = jobs_.size();
        }
        ++stats_->busy;
        serve(std::move(c));
        --stats_->busy;
    }
}

void GatedServer::serve(std::unique_ptr<GateConnection> c) {
    const RequestFrame frame = frame_request(c->received, limits_.max_payload_bytes);
    BoundedStream strm(*c, limits_, frame.head_bytes);
    const bool last = ++c->requests >= kMaxRequestsPerConnection || stopping_;
    bool connection_closed = false;
    const bool written = process_request(strm, last, connection_closed, [&strm, &frame](httplib::Request& req) {
        // Ranges are applied by the handlers that serve files (see http_ranges.hpp); httplib
        // would apply them to every answer, JSON included.
        req.ranges.clear();
        // A compressed body would be inflated whole before any handler could refuse it.
        req.headers.erase("Content-Encoding");
        // The gate received the whole body (frame.body_bytes, at most max_body_bytes) before
        // handing the request over; no endpoint takes one, so the connection closes after it.
        strm.allow_body(static_cast<std::size_t>(frame.body_bytes));
        if (frame.body_bytes > 0) strm.spoil();
    });
    if (!written || last || connection_closed || strm.spoiled()) return;  // closes the socket
    c->received.erase(0, c->consumed);                                    // a pipelined next request stays for the gate
    c->consumed = 0;
    c->idle = true;
    c->admitted = Clock::now();
    c->deadline = c->admitted + std::chrono::seconds(limits_.keep_alive_timeout_s);
    hand_back(std::move(c));
}

void GatedServer::hand_back(std::unique_ptr<GateConnection> c) {
    {
        std::lock_guard lock(inbox_mutex_);
        if (stopping_) return;
        inbox_.push_back(std::move(c));
    }
    wake();
}

}  // namespace skyprobe::daemon
