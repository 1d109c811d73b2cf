// Archive files over HTTP: one shared download throttle, and a file streamed with ETag,
// Last-Modified, If-None-Match and byte ranges (single and multipart). Internal to the daemon's
// HTTP API.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include <httplib.h>

#include "skyprobe/storage/archive.hpp"

namespace skyprobe::daemon {

// All downloads together at most `bytes_per_s`: each chunk books its send time on one shared
// timeline and its HTTP thread sleeps until then. Real (steady) time on purpose: bandwidth is a
// property of the link, not of the (possibly accelerated) observatory clock.
class DownloadThrottle {
public:
    explicit DownloadThrottle(std::uint64_t bytes_per_s) : bytes_per_s_(static_cast<double>(bytes_per_s)) {}
    void acquire(std::size_t bytes) {
        if (bytes_per_s_ <= 0.0) return;
        std::chrono::steady_clock::time_point send_at;
        {
            std::lock_guard lock(mutex_);
            const auto now = std::chrono::steady_clock::now();
            if (next_ < now) next_ = now;  // idle time is not banked as a burst
            send_at = next_;
            next_ += std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                std::chrono::duration<double>(static_cast<double>(bytes) / bytes_per_s_));
        }
        std::this_thread::sleep_until(send_at);
    }

private:
    double bytes_per_s_;
    std::mutex mutex_;
    std::chrono::steady_clock::time_point next_{};
};

// Streams `relative_path` from the archive. `immutable`: a probe's numbered files never change;
// "latest" does, and is revalidated (ETag). `download_name` (when not empty) is the attachment's
// file name. Throws ApiError: 404 for a missing file, 416 for a range it cannot serve.
void serve_file(const httplib::Request& req, httplib::Response& res, const Archive& archive,
                const std::string& relative_path, const std::string& content_type, const std::string& download_name,
                const std::string& etag_seed, bool immutable, const std::shared_ptr<DownloadThrottle>& throttle);

}  // namespace skyprobe::daemon
