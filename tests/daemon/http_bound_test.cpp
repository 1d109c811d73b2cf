// The HTTP server's accepted-connection queue is bounded: with every worker busy and the queue
// full, the next connection gets a quick 503 "overloaded" (Retry-After, Connection: close) instead
// of waiting in an ever-growing queue; once workers free up, requests are served again. Real
// loopback sockets hold the workers: connected, silent clients, as a slow or hostile client is.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <httplib.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/daemon_test_support.hpp"
#include "skyprobe/daemon/http_api.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {
namespace {

using namespace testing_support;
using nlohmann::json;
using namespace std::chrono_literals;

// A TCP connection to 127.0.0.1:port that sends nothing until closed.
class SilentClient {
public:
    explicit SilentClient(int port) : fd_(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0)) {
        if (fd_ < 0) throw std::runtime_error("socket() failed");
        sockaddr_in addr{};
        addr.sin_family = AF_INET;
        addr.sin_port = htons(static_cast<std::uint16_t>(port));
        addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
            ::close(fd_);
            throw std::runtime_error("connect() to 127.0.0.1:" + std::to_string(port) + " failed");
        }
    }
    ~SilentClient() { close(); }
    SilentClient(const SilentClient&) = delete;
    SilentClient& operator=(const SilentClient&) = delete;
    void close() {
        if (fd_ >= 0) ::close(fd_);
        fd_ = -1;
    }

private:
    int fd_;
};

TEST(HttpBound, ConnectionsBeyondTheQueueGetAQuick503AndServiceResumes) {
    TempDir dir("httpbound");
    ServiceOptions options;
    // Before dawn: the loop sleeps, so nothing but these connections uses the workers.
    options.config = simulator_config(dir.path / "data", std::chrono::hours(3));
    options.serve_http = false;
    Service service(std::move(options));
    service.start();

    HttpOptions http;
    http.host = "127.0.0.1";
    http.port = 0;
    http.threads = 2;
    http.max_queued_connections = 1;
    http.worker_nice = 0;
    // Long enough that the silent clients hold their workers however slow this machine is.
    http.read_timeout_s = 60;
    http.keep_alive_timeout_s = 60;
    HttpApi api(service, http);
    api.start();
    {
        httplib::Client ok("127.0.0.1", api.port());
        auto r = ok.Get("/api/v1/status");
        ASSERT_TRUE(r);
        EXPECT_EQ(r->status, 200);
    }
    ASSERT_TRUE(wait_for([&] { return api.connection_stats().busy == 0; }, 10s));

    std::vector<std::unique_ptr<SilentClient>> silent;
    auto describe = [&] {
        const auto st = api.connection_stats();
        return "busy " + std::to_string(st.busy) + " queued " + std::to_string(st.queued) + " shed " +
               std::to_string(st.shed);
    };
    // One at a time: a connection accepted before a worker has taken the previous one would find
    // the one-slot queue full (that is the bound working, but not what this step sets up).
    for (std::size_t i = 1; i <= 2; ++i) {
        silent.push_back(std::make_unique<SilentClient>(api.port()));
        ASSERT_TRUE(wait_for([&] { return api.connection_stats().busy == i; }, 10s)) << describe();
    }
    silent.push_back(std::make_unique<SilentClient>(api.port()));
    ASSERT_TRUE(wait_for([&] { return api.connection_stats().queued == 1; }, 10s)) << describe();
    EXPECT_EQ(api.connection_stats().shed, 0u);

    // Both workers busy, the queue full: the next request is answered at once with a 503.
    httplib::Client c("127.0.0.1", api.port());
    c.set_read_timeout(10, 0);
    auto r = c.Get("/api/v1/status");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 503);
    EXPECT_EQ(r->get_header_value("Retry-After"), "1");
    EXPECT_EQ(r->get_header_value("Connection"), "close");
    const json body = json::parse(r->body);
    EXPECT_EQ(body["error"]["code"], "overloaded");
    EXPECT_NE(body["error"]["message"].get<std::string>().find("1 queued"), std::string::npos);
    EXPECT_EQ(api.connection_stats().shed, 1u);
    EXPECT_EQ(api.connection_stats().queued, 1u);  // nothing grew past the bound

    // The silent clients go away: the workers are free and requests are served again.
    silent.clear();
    ASSERT_TRUE(wait_for(
        [&] {
            const auto s = api.connection_stats();
            return s.busy == 0 && s.queued == 0;
        },
        10s));
    httplib::Client again("127.0.0.1", api.port());
    again.set_read_timeout(10, 0);
    auto ok = again.Get("/api/v1/status");
    ASSERT_TRUE(ok);
    EXPECT_EQ(ok->status, 200);
    EXPECT_EQ(api.connection_stats().shed, 1u);
    api.stop();
    service.stop();
}

}  // namespace
}  // namespace skyprobe::daemon
