#include "skyprobe/daemon/http_api.hpp"

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <condition_variable>
#include <cstring>
#include <ctime>
#include <deque>
#include <mutex>
#include <set>

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "http_products.hpp"
#include "http_support.hpp"
#include "skyprobe/base/percent_encoding.hpp"
#include "skyprobe/daemon/http_gate.hpp"
#include "skyprobe/daemon/http_ranges.hpp"
#include "skyprobe/daemon/service.hpp"
#include "http_dashboard.hpp"
#include "skyprobe/storage/paths.hpp"

namespace skyprobe::daemon {

using nlohmann::json;

bool tokens_equal(const std::string& a, const std::string& b) {
    unsigned char diff = a.size() == b.size() ? 0 : 1;
    const std::size_t n = std::max(a.size(), b.size());
    for (std::size_t i = 0; i < n; ++i) {
        const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
        const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
        diff |= static_cast<unsigned char>(x ^ y);
    }
    return diff == 0;
}

std::string http_date(std::int64_t unix_seconds) {
    const std::time_t t = static_cast<std::time_t>(unix_seconds);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[64];
    std::strftime(buf, sizeof buf, "%a, %d %b %Y %H:%M:%S GMT", &tm);
    return buf;
}

bool lower_current_thread_priority(int increment) {
    if (increment <= 0) return true;
    // Relative to the main thread (the process's own nice, e.g. systemd's Nice=), not to this
    // thread's: threads inherit their creator's nice, and httplib starts its workers from the
    // already lowered accept thread, so a relative step would compound (10 + 10 -> 19).
    errno = 0;
    const int base = ::getpriority(PRIO_PROCESS, static_cast<id_t>(::getpid()));
    if (base == -1 && errno != 0) return false;
    return ::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), std::min(19, base + increment)) == 0;
}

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

namespace {

constexpr std::size_t kStreamChunkBytes = 64 * 1024;

// The JSON body of an answer httplib itself gave a status (no route, a bad method, a limit).
void send_error_page(const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty() || res.status == 304) return;
    switch (res.status) {
        case 404:
            send_error(res, {404, "not_found", "no such endpoint: " + req.path.substr(0, 100)});
            break;
        case 405:
            send_error(res, {405, "method_not_allowed", "method not allowed here"});
            break;
        case 413:
            send_error(res, {413, "payload_too_large", "request body too large"});
            break;
        case 414:
            send_error(res, {414, "uri_too_long", "request URI too long"});
            break;
        case 416:
            send_error(res, {416, "range_not_satisfiable", "malformed Range header"});
            break;
        default:
            if (res.status >= 400) send_error(res, {res.status, "http_" + std::to_string(res.status), "request failed"});
    }
}

std::string iso(UtcTime t) { return format_iso8601_utc(t); }

json site_json(const Site& s) {
    return {{"latitude_deg", s.latitude_deg}, {"longitude_deg", s.longitude_deg}, {"elevation_m", s.elevation_m}};
}

json probe_json(const ProbeRow& p, bool with_frames) {
    const std::string base = "/api/v1/probes/" + std::to_string(p.id);
    json j{{"id", p.id},
           {"capture_start", iso(p.capture_start)},
           {"capture_end", iso(p.capture_end)},
           {"site", site_json(p.site)},
           {"strategy", p.strategy},
           {"calibration_id", p.calibration_id},
           {"camera", {{"backend", p.camera_backend}, {"model", p.camera_model}, {"simulated", p.simulated}}},
           {"simulated", p.simulated},
           {"flags", p.flags},
           {"frame_count", p.frame_count},
           {"sun", {{"azimuth_deg", p.sun_azimuth_deg}, {"elevation_deg", p.sun_elevation_deg}}},
           {"motion_dropped_samples", p.motion_dropped_samples},
           {"status", to_string(p.status)},
           {"url", base},
           {"exr", {{"url", base + ".exr"}, {"bytes", p.exr_byte_size}, {"sha256", p.exr_sha256}}},
           {"jpeg", p.jpeg_path.empty() ? json(nullptr) : json{{"url", base + ".jpg"}, {"bytes", p.jpeg_byte_size}}}};
    if (with_frames) {
        json frames = json::array();
        for (const auto& f : p.frames) {
            frames.push_back({{"index", f.index},
                              {"f_number", f.settings.f_number},
                              {"shutter_s", f.settings.shutter_s},
                              {"iso", f.settings.iso},
                              {"exposure_start", iso(f.exposure_start)},
                              {"exposure_end", iso(f.exposure_end)},
                              {"saturated_sky_fraction", f.saturated_sky_fraction},
                              {"underexposed_sky_fraction", f.underexposed_sky_fraction},
                              {"reason", f.reason},
                              {"raw_kept", f.raw_path.has_value()}});
        }
        j["frames"] = std::move(frames);
    }
    return j;
}

json optional_time(const std::optional<UtcTime>& t) { return t ? json(iso(*t)) : json(nullptr); }

// The camera's recovery ladder: where it stands, its last failure, when it tries again.
json recovery_json(const CameraRecoveryStatus& r) {
    const CameraHealth& h = r.health;
    json last_failure = nullptr;
    if (r.ladder && !h.last_error.empty()) {
        last_failure = {{"message", h.last_error},
                        {"kind", h.last_error_kind ? json(to_string(*h.last_error_kind)) : json(nullptr)},
                        {"time", optional_time(r.last_failure_at)}};
    }
    return {{"ladder", r.ladder},
            {"step", r.step},
            {"available", r.ladder ? h.available : true},
            {"port", h.port.empty() ? json(nullptr) : json(h.port)},
            {"consecutive_failures", h.consecutive_failures},
            {"last_failure", last_failure},
            {"last_step", r.last_step ? json(to_string(*r.last_step)) : json(nullptr)},
            {"last_step_at", optional_time(r.last_step_at)},
            {"unavailable_since", optional_time(h.unavailable_since)},
            {"backoff_until", optional_time(h.next_attempt)},
            {"next_retry_at", optional_time(r.next_retry_at)},
            {"sampled_at", optional_time(r.sampled_at)},
            {"steps",
             {{"retry_frame", h.retries},
              {"reopen", h.reopens},
              {"usb_reset", h.usb_resets},
              {"autodetect", h.autodetects},
              {"unavailable", h.unavailable_episodes}}},
            {"recoveries", h.recoveries},
            {"frames_ok", h.frames_ok},
            {"frames_failed", h.frames_failed}};
}

// While sleeping through a night: which rule ended the day and the dawn elevation of the wake-up.
json night_json(const ServiceStatus& s) {
    if (!s.night_rule) return nullptr;
    return {{"rule", to_string(*s.night_rule)}, {"wake_elevation_deg", s.wake_elevation_deg}};
}

// The latest probe not archived because too little of its sky was measured.
json unmeasurable_json(const ServiceStatus& s) {
    if (!s.sky_unmeasurable) return nullptr;
    const UnmeasurableSky& u = *s.sky_unmeasurable;
    return {{"time", iso(u.time)},
            {"frames", u.frames},
            {"sun_elevation_deg", u.sun_elevation_deg},
            {"zenith_cd_m2", u.zenith_cd_m2},
            {"valid_sky_fraction", u.valid_sky_fraction},
            {"message", u.message}};
}

json status_json(const ServiceStatus& s, const Service& service) {
    std::string detail = to_string(s.state);
    if (s.state == ServiceState::sleeping && s.sleeping_until) detail += " until " + iso(*s.sleeping_until);
    if (s.state == ServiceState::degraded) {
        detail += " (";
        for (std::size_t i = 0; i < s.degraded_reasons.size(); ++i) detail += (i ? ", " : "") + s.degraded_reasons[i];
        detail += ")";
    }
    json j{{"state", to_string(s.state)},
           {"state_detail", detail},
           {"sleeping_until", s.sleeping_until ? json(iso(*s.sleeping_until)) : json(nullptr)},
           {"night", night_json(s)},
           {"dusk_floor_deg", s.dusk_floor_deg ? json(*s.dusk_floor_deg) : json(nullptr)},
           {"degraded_reasons", s.degraded_reasons},
           {"paused", s.paused},
           {"camera",
            {{"backend", s.camera.backend},
             {"make", s.camera.make},
             {"model", s.camera.model},
             {"serial", s.camera.serial},
             {"connected", s.camera_connected},
             {"simulated", s.camera.simulated},
             {"recovery", recovery_json(s.camera_recovery)}}},
           {"last_probe", s.last_probe ? probe_json(*s.last_probe, false) : json(nullptr)},
           {"sky_unmeasurable", unmeasurable_json(s)},
           {"next_probe_at", s.next_probe_at && !s.paused ? json(iso(*s.next_probe_at)) : json(nullptr)},
           {"probes_today", s.probes_today},
           {"time_zone", service.time_zone().name()},
           {"disk",
            {{"free_bytes", s.storage.free_bytes},
             {"min_free_bytes", s.storage.min_free_bytes},
             {"archive_bytes", s.archive_bytes},
             {"degraded", s.storage.degraded}}},
           {"archive",
            {{"closing", s.archive_queue.closing},
             {"writing", s.archive_queue.writing},
             {"writing_since", optional_time(s.archive_queue.writing_since)},
             {"waiting", s.archive_queue.waiting},
             {"max_waiting", s.archive_queue.max_waiting},
             {"handed_off", s.archive_queue.handed_off},
             {"written", s.archive_queue.written},
             {"backlog_waits", s.archive_queue.backlog_waits},
             {"abandoned", s.archive_queue.abandoned},
             {"last_write_s", s.archive_queue.last_write_s}}},
           {"clock",
            {{"now", iso(s.clock_now)},
             {"speed", s.clock_speed},
             {"simulated", s.clock_simulated},
             {"offset_s", s.clock_offset_s},
             {"description", s.clock_simulated ? "simulated clock" : "real clock"},
             {"steps",
              {{"count", s.clock_steps.count},
               {"last_seen_at", optional_time(s.clock_steps.last_seen_at)},
               {"last_amount_s", s.clock_steps.last_amount_s},
               {"captures_resume_at", optional_time(s.clock_steps.captures_resume_at)}}}}},
           {"uptime_s", s.uptime_s},
           {"consecutive_failures", s.consecutive_failures},
           {"last_error", s.last_error ? json{{"time", iso(s.last_error->time)}, {"message", s.last_error->message}}
                                       : json(nullptr)}};
    return j;
}

UtcTime parse_time_param(const std::string& name, const std::string& text) {
    if (text.size() > 40) throw ApiError{400, "bad_parameter", name + " is too long"};
    try {
        return parse_iso8601(text);
    } catch (const std::exception& e) {
        throw ApiError{400, "bad_parameter",
                       name + ": '" + text + "' is not an ISO-8601 time with a zone (" + e.what() + ")"};
    }
}

// An open archive file, streamed with pread: HTTP threads never hold a lock while sending.
struct OpenFile {
    int fd = -1;
    std::uint64_t size = 0;
    std::int64_t mtime_s = 0;
    ~OpenFile() {
        if (fd >= 0) ::close(fd);
    }
};

// RFC 7232 §3.2: "*" matches any current file only as the whole field value.
bool etag_matches(const std::string& if_none_match, const std::string& etag) {
    std::size_t pos = 0;
    while (pos < if_none_match.size()) {
        auto comma = if_none_match.find(',', pos);
        if (comma == std::string::npos) comma = if_none_match.size();
        std::string tag = if_none_match.substr(pos, comma - pos);
        tag.erase(0, tag.find_first_not_of(" \t"));
        tag.erase(tag.find_last_not_of(" \t") + 1);
        if (tag == "*" && pos == 0 && comma == if_none_match.size()) return true;
        if (tag.rfind("W/", 0) == 0) tag = tag.substr(2);  // weak comparison, RFC 7232 §3.2
        if (tag == etag) return true;
        pos = comma + 1;
    }
    return false;
}

// Streams `pieces` (literal bytes and spans of the open file) as one body of known length.
void set_body_pieces(httplib::Response& res, const std::shared_ptr<OpenFile>& file, std::vector<BodyPiece> pieces,
                     const std::string& content_type, const std::shared_ptr<DownloadThrottle>& throttle) {
    const std::uint64_t length = total_length(pieces);
    auto shared = std::make_shared<const std::vector<BodyPiece>>(std::move(pieces));
    res.set_content_provider(
        static_cast<std::size_t>(length), content_type,
        [file, shared, throttle](std::size_t offset, std::size_t, httplib::DataSink& sink) {
            std::uint64_t at = 0;
            for (const BodyPiece& piece : *shared) {
                if (offset >= at + piece.length()) {
                    at += piece.length();
                    continue;
                }
                const std::uint64_t within = offset - at;
                if (!piece.file_length) return sink.write(piece.literal.data() + within, piece.literal.size() - within);
                std::vector<char> buf(
                    static_cast<std::size_t>(std::min<std::uint64_t>(piece.file_length - within, kStreamChunkBytes)));
                const ssize_t n =
                    ::pread(file->fd, buf.data(), buf.size(), static_cast<off_t>(piece.file_offset + within));
                if (n <= 0) return false;
                throttle->acquire(static_cast<std::size_t>(n));
                return sink.write(buf.data(), static_cast<std::size_t>(n));
            }
            return false;
        });
}

// `immutable`: a probe's numbered files never change; "latest" does, and is revalidated (ETag).
void serve_file(const httplib::Request& req, httplib::Response& res, const Archive& archive,
                const std::string& relative_path, const std::string& content_type, const std::string& download_name,
                const std::string& etag_seed, bool immutable, const std::shared_ptr<DownloadThrottle>& throttle) {
    if (relative_path.empty() || !is_safe_relative_path(relative_path)) {
        throw ApiError{404, "file_not_found", "this probe has no such file"};
    }
    auto file = std::make_shared<OpenFile>();
    file->fd = open_beneath(archive.data_dir(), relative_path);
    struct stat st {};
    if (file->fd < 0 || ::fstat(file->fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        throw ApiError{404, "file_missing", "the file of this probe is missing from the archive"};
    }
    file->size = static_cast<std::uint64_t>(st.st_size);
    file->mtime_s = static_cast<std::int64_t>(st.st_mtime);
    const std::string etag = "\"" + etag_seed + "-" + std::to_string(file->size) + "\"";
    res.set_header("ETag", etag);
    res.set_header("Last-Modified", http_date(file->mtime_s));
    res.set_header("Accept-Ranges", "bytes");
    res.set_header("Cache-Control", immutable ? "public, max-age=31536000, immutable" : "no-cache");
    if (!download_name.empty()) res.set_header("Content-Disposition", "attachment; filename=\"" + download_name + "\"");
    if (req.has_header("If-None-Match") && etag_matches(req.get_header_value("If-None-Match"), etag)) {
        res.status = 304;
        return;
    }
    const RangeRequest range = parse_byte_ranges(req.get_header_value("Range"), file->size);
    switch (range.verdict) {
        case RangeVerdict::whole:
            res.status = 200;
            if (file->size == 0) {
                res.set_content("", content_type);
            } else {
                set_body_pieces(res, file, {{"", 0, file->size}}, content_type, throttle);
            }
            return;
        case RangeVerdict::partial:
            break;
        case RangeVerdict::too_many:
            res.set_header("Content-Range", "bytes */" + std::to_string(file->size));
            throw ApiError{416, "too_many_ranges",
                           "at most " + std::to_string(kMaxByteRanges) + " ranges may be asked for at once"};
        case RangeVerdict::malformed:
            throw ApiError{416, "range_not_satisfiable", "malformed Range header"};
        case RangeVerdict::unsatisfiable:
            res.set_header("Content-Range", "bytes */" + std::to_string(file->size));
            throw ApiError{416, "range_not_satisfiable",
                           "the requested range lies outside the file's " + std::to_string(file->size) + " bytes"};
    }
    res.status = 206;
    if (range.ranges.size() == 1) {
        const ByteRange& r = range.ranges.front();
        res.set_header("Content-Range", "bytes " + std::to_string(r.first) + "-" + std::to_string(r.last) + "/" +
                                            std::to_string(file->size));
        set_body_pieces(res, file, {{"", r.first, r.length()}}, content_type, throttle);
        return;
    }
    const std::string boundary = "skyprobe-" + etag_seed.substr(0, 24);
    set_body_pieces(res, file, multipart_byteranges(range.ranges, file->size, content_type, boundary),
                    "multipart/byteranges; boundary=" + boundary, throttle);
}

// RFC 3986's unreserved characters: the only ones a query value may carry as themselves.
bool unreserved_in_url(unsigned char c) { return std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~'; }

std::string url_encode(const std::string& text) { return percent_encode(text, unreserved_in_url); }

std::string download_base(const ProbeRow& row) {
    std::string name = row.exr_path.substr(row.exr_path.find_last_of('/') + 1);
    if (auto dot = name.rfind('.'); dot != std::string::npos) name.resize(dot);
    return "skyprobe-" + name;
}

}  // namespace

namespace {

// The bounds the gate relies on: at least one worker, queue slot and connection.
HttpOptions sane(HttpOptions o) {
    o.threads = std::max(1, o.threads);
    o.max_queued_connections = std::max<std::size_t>(1, o.max_queued_connections);
    o.max_connections = std::max<std::size_t>(1, o.max_connections);
    return o;
}

}  // namespace

HttpApi::HttpApi(Service& service, HttpOptions options)
    : service_(service),
      options_(sane(std::move(options))),
      throttle_(std::make_shared<DownloadThrottle>(options_.download_bytes_per_s)),
      queue_(std::make_shared<ConnectionQueue>()),
      server_(std::make_unique<GatedServer>(options_, queue_,
                                            [&service](int status) { service.metrics().record_http(status); })) {
    install_routes();
}

ConnectionQueueStats HttpApi::connection_stats() const {
    ConnectionQueueStats s;
    s.workers = queue_->workers;
    s.max_queued = queue_->max_queued;
    s.busy = queue_->busy;
    s.queued = queue_->queued;
    s.shed = queue_->shed;
    s.waiting = queue_->waiting;
    s.evicted = queue_->evicted;
    return s;
}

HttpApi::~HttpApi() { stop(); }

void HttpApi::start() {
    const int nice = options_.worker_nice;
    server_->set_read_timeout(options_.read_timeout_s, 0);
    server_->set_write_timeout(options_.write_timeout_s, 0);
    server_->set_idle_interval(0, 100000);
    server_->set_payload_max_length(options_.max_payload_bytes);
    server_->set_keep_alive_timeout(options_.keep_alive_timeout_s);
    // Small JSON answers must not wait for Nagle + delayed ACK (~40 ms per request otherwise).
    server_->set_tcp_nodelay(true);
    if (options_.port == 0) {
        port_ = server_->bind_to_any_port(options_.host);
        if (port_ <= 0) throw std::runtime_error("http: cannot bind " + options_.host + " to any port");
    } else {
        if (!server_->bind_to_port(options_.host, options_.port)) {
            throw std::runtime_error("http: cannot bind " + options_.host + ":" + std::to_string(options_.port) +
                                     " (in use, or not an address of this machine) — see http.listen");
        }
        port_ = options_.port;
    }
    server_->start_gate();
    thread_ = std::thread([this, nice] {
        lower_current_thread_priority(nice);  // the accept loop, like the workers
        server_->listen_after_bind();
    });
    spdlog::info(
        "event=http_threads workers={} nice_increment={} download_bytes_per_s={} max_connections={} "
        "max_header_bytes={} max_body_bytes={} header_timeout_s={}",
        options_.threads, nice, options_.download_bytes_per_s, options_.max_connections, options_.max_header_bytes,
        options_.max_payload_bytes, options_.header_timeout_s);
}

void HttpApi::stop() {
    if (server_) server_->stop();
    if (thread_.joinable()) thread_.join();
    if (server_) server_->stop_gate();
}

void HttpApi::install_routes() {
    auto& s = *server_;
    Service& svc = service_;
    const std::shared_ptr<DownloadThrottle> throttle = throttle_;

    const auto guarded = [](auto handler) { return guard_api_errors(std::move(handler)); };

    s.set_pre_routing_handler([](const httplib::Request& req, httplib::Response& res) {
        // The decoded path may not climb: "..", encoded dots and NULs are refused before routing.
        std::string lower = req.target;
        std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
        if (req.path.find("..") != std::string::npos || req.path.find('\0') != std::string::npos ||
            req.path.find('\\') != std::string::npos || lower.find("%2e%2e") != std::string::npos ||
            lower.find("%2f") != std::string::npos || lower.find("%00") != std::string::npos) {
            send_error(res, {400, "bad_path", "path segments like '..' are not allowed"});
            return httplib::Server::HandlerResponse::Handled;
        }
        return httplib::Server::HandlerResponse::Unhandled;
    });
    // httplib calls the error handler outside its own try block, so nothing may escape it: an
    // exception here would end the process.
    s.set_error_handler([](const httplib::Request& req, httplib::Response& res) noexcept {
        try {
            send_error_page(req, res);
        } catch (...) {
            res.set_content(R"({"error":{"code":"internal","message":"internal error"}})", "application/json");
        }
    });
    // An exception that escapes a handler is answered as an internal error without httplib's
    // EXCEPTION_WHAT header, which would hand its text to the client.
    s.set_exception_handler([](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
        std::string what = "unknown exception";
        try {
            if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
            what = e.what();
        } catch (...) {
        }
        spdlog::error("event=http_error path={} reason=\"{}\"", req.path, what);
        res.status = 500;
        res.set_content(R"({"error":{"code":"internal","message":"internal error; see the daemon log"}})",
                        "application/json");
    });
    s.set_logger([&svc](const httplib::Request& req, const httplib::Response& res) {
        svc.metrics().record_http(res.status);
        spdlog::debug("event=http method={} path={} status={}", req.method, req.path, res.status);
    });

    install_dashboard_routes(s, svc);
    s.Get("/healthz", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const auto st = svc.status();
              const bool ok = st.loop_alive;
              send_json(res, ok ? 200 : 503,
                        {{"status", ok ? "ok" : "capture loop not running"}, {"state", to_string(st.state)}});
          }));
    s.Get("/metrics", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              res.set_content(svc.metrics().render_prometheus(svc.gauges()),
                              "text/plain; version=0.0.4; charset=utf-8");
          }));
    s.Get("/api/v1/status", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              send_json(res, 200, status_json(svc.status(), svc));
          }));
    s.Get("/api/v1/probes", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {"date", "from", "to", "limit", "cursor"});
              ProbeQuery q;
              json window;
              if (req.has_param("date")) {
                  if (req.has_param("from") || req.has_param("to")) {
                      throw ApiError{400, "bad_parameter", "use either date or from/to, not both"};
                  }
                  const std::string text = req.get_param_value("date");
                  std::chrono::year_month_day day;
                  try {
                      day = parse_date(text);
                  } catch (const std::invalid_argument& e) {
                      throw ApiError{400, "bad_date", e.what()};
                  }
                  const auto [begin, end] = svc.time_zone().local_day_utc(day);
                  q.from = begin;
                  q.to = end;
                  window = {{"date", text}, {"time_zone", svc.time_zone().name()}};
              }
              if (req.has_param("from")) q.from = parse_time_param("from", req.get_param_value("from"));
              if (req.has_param("to")) q.to = parse_time_param("to", req.get_param_value("to"));
              if (q.from && q.to && *q.to < *q.from) throw ApiError{400, "bad_parameter", "to is before from"};
              if (req.has_param("limit")) {
                  const std::string text = req.get_param_value("limit");
                  int limit = 0;
                  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), limit);
                  if (ec != std::errc{} || ptr != text.data() + text.size() || limit < 1 || limit > kMaxPageLimit) {
                      throw ApiError{400, "bad_limit",
                                     "limit must be an integer in [1, " + std::to_string(kMaxPageLimit) + "], not '" +
                                         text.substr(0, 40) + "'"};
                  }
                  q.limit = limit;
              }
              if (req.has_param("cursor")) q.cursor = req.get_param_value("cursor");
              const ProbePage page = svc.catalog().list(q);
              json probes = json::array();
              for (const auto& p : page.probes) probes.push_back(probe_json(p, false));
              window["from"] = q.from ? json(iso(*q.from)) : json(nullptr);
              window["to"] = q.to ? json(iso(*q.to)) : json(nullptr);
              json body{{"probes", std::move(probes)},
                        {"count", page.probes.size()},
                        {"window", window},
                        {"next_cursor", page.next_cursor ? json(*page.next_cursor) : json(nullptr)}};
              if (page.next_cursor) {
                  std::string next =
                      "/api/v1/probes?limit=" + std::to_string(q.limit) + "&cursor=" + url_encode(*page.next_cursor);
                  if (req.has_param("date")) next += "&date=" + req.get_param_value("date");
                  if (req.has_param("from")) next += "&from=" + url_encode(req.get_param_value("from"));
                  if (req.has_param("to")) next += "&to=" + url_encode(req.get_param_value("to"));
                  body["next"] = next;
              }
              send_json(res, 200, body);
          }));
    s.Get(R"(/api/v1/probes/([^/]+))", guarded([&svc, throttle](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {"size"});
              std::string name = req.matches[1];
              std::string ext;
              // One extension at most: "1.jpg.exr" is no probe's name.
              for (const char* e : {".exr", ".jpg"}) {
                  if (ext.empty() && name.size() > 4 && name.compare(name.size() - 4, 4, e) == 0) {
                      ext = e;
                      name.resize(name.size() - 4);
                  }
              }
              std::optional<ProbeRow> row;
              if (name == "latest") {
                  row = svc.catalog().latest();
                  if (!row) throw ApiError{404, "no_probes", "the archive has no probes yet"};
              } else {
                  const std::int64_t id = parse_id(name);
                  row = svc.catalog().by_id(id);
                  if (!row) throw ApiError{404, "unknown_probe", "no probe with id " + std::to_string(id)};
              }
              if (req.has_param("size") && ext != ".jpg") {
                  throw ApiError{400, "unknown_parameter", "size applies to the preview ({id}.jpg) only"};
              }
              if (ext.empty()) {
                  if (name == "latest") row = svc.catalog().by_id(row->id);  // with frames
                  json body = probe_json(*row, true);
                  body["products"] = probe_products_json(svc.catalog(), row->id);
                  send_json(res, 200, body);
                  return;
              }
              if (row->status == ProbeStatus::missing) {
                  throw ApiError{410, "file_missing",
                                 "probe " + std::to_string(row->id) + "'s file is missing from the archive"};
              }
              if (ext == ".exr") {
                  serve_file(req, res, svc.archive(), row->exr_path, "image/x-exr", download_base(*row) + ".exr",
                             row->exr_sha256.empty() ? "exr-" + std::to_string(row->id) : row->exr_sha256,
                             name != "latest", throttle);
              } else {
                  if (row->jpeg_path.empty()) throw ApiError{404, "no_preview", "this probe has no JPEG preview"};
                  if (req.has_param("size")) return serve_thumbnail(req, res, svc, *row);
                  serve_file(
                      req, res, svc.archive(), row->jpeg_path, "image/jpeg", "",
                      "jpg-" + (row->exr_sha256.empty() ? std::to_string(row->id) : row->exr_sha256.substr(0, 32)),
                      name != "latest", throttle);
              }
          }));

    install_product_routes(s, svc);

    // Control: a bearer token from the config; refused outright when none is configured.
    auto control = [&svc, guarded](auto action) {
        return guarded([&svc, action](const httplib::Request& req, httplib::Response& res) {
            check_params(req, {});
            const auto token = svc.config().http.control_token;
            if (!token || token->empty()) {
                throw ApiError{403, "control_disabled",
                               "control endpoints are disabled: set http.control_token_file (or http.control_token) "
                               "in the config"};
            }
            const std::string auth = req.get_header_value("Authorization");
            const std::string prefix = "Bearer ";
            if (auth.rfind(prefix, 0) != 0 || !tokens_equal(auth.substr(prefix.size()), *token)) {
                res.set_header("WWW-Authenticate", "Bearer realm=\"skyprobe\"");
                throw ApiError{401, "unauthorized", "missing or wrong bearer token"};
            }
            action(svc, res);
        });
    };
    s.Post("/api/v1/capture", control([](Service& service, httplib::Response& res) {
               service.request_capture();
               // Accepted, not done: the loop starts the probe as soon as it is between probes (a probe in
               // progress finishes first), hands it to the archive writer, and it shows in
               // /api/v1/probes/latest once its catalog row is committed.
               send_json(
                   res, 202,
                   {{"accepted", true},
                    {"message", "a probe will be captured now; it appears in /api/v1/probes/latest once archived"}});
           }));
    s.Post("/api/v1/pause", control([](Service& service, httplib::Response& res) {
               service.pause();
               send_json(res, 200, {{"paused", true}});
           }));
    s.Post("/api/v1/resume", control([](Service& service, httplib::Response& res) {
               service.resume();
               send_json(res, 200, {{"paused", false}});
           }));
}

}  // namespace skyprobe::daemon
