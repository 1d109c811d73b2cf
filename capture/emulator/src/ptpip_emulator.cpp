#include "skyprobe/capture/ptpip_emulator.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

#include <spdlog/spdlog.h>

#include "skyprobe/capture/ptpip_wire.hpp"
#include "skyprobe/capture/raw_io.hpp"

namespace skyprobe::emulator {

namespace {

using Bytes = std::vector<std::uint8_t>;
using SteadyClock = std::chrono::steady_clock;

// Data packets carry at most this much payload; the last piece goes in the EndData packet.
constexpr std::size_t kChunkBytes = 256 * 1024;
// PTP's ExposureTime unit is 0.0001 s, FNumber's is 0.01.
constexpr double kExposureUnitsPerSecond = 10000.0;
constexpr double kFNumberUnits = 100.0;
// ExposureProgramMode values (PTP 1.0, table 5.5.11) and ExposureMeteringMode values.
constexpr std::uint32_t kProgramManual = 1;
constexpr std::uint32_t kProgramAperturePriority = 3;
constexpr std::vector<std::uint32_t>::size_type kMeteringModes = 3;  // average, centre, multi-spot
// Metering aims the frame's mean at this fraction of the raw range (a mid-grey).
constexpr double kMeteringTargetFraction = 0.18;

struct FaultName {
    Fault fault;
    const char* name;
};
constexpr FaultName kFaultNames[] = {
    {Fault::drop_mid_transfer, "drop_mid_transfer"},
    {Fault::no_capture_complete, "no_capture_complete"},
    {Fault::device_busy, "device_busy"},
    {Fault::stall_transfer, "stall_transfer"},
    {Fault::refuse_property, "refuse_property"},
    {Fault::ignore_property, "ignore_property"},
    {Fault::av_not_metered, "av_not_metered"},
};

bool write_all(int fd, const Bytes& data) {
    std::size_t sent = 0;
    while (sent < data.size()) {
        const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return false;
        sent += static_cast<std::size_t>(n);
    }
    return true;
}

bool read_exact(int fd, std::uint8_t* out, std::size_t size) {
    std::size_t got = 0;
    while (got < size) {
        const ssize_t n = ::recv(fd, out + got, size - got, 0);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return false;
        got += static_cast<std::size_t>(n);
        // libgphoto2 writes a data phase as two small writes (StartData, then the data): with
        // Nagle on its side and delayed ACKs on ours, the second waits ~40 ms. Acknowledge at
        // once, as a camera does (QUICKACK does not stick, so it is set after every read).
        const int one = 1;
        ::setsockopt(fd, IPPROTO_TCP, TCP_QUICKACK, &one, sizeof one);
    }
    return true;
}

struct Packet {
    std::uint32_t type = 0;
    Bytes payload;
};

// Reads one PTP/IP packet; empty when the peer closed or sent a nonsensical length.
std::optional<Packet> read_packet(int fd) {
    std::uint8_t header[ptp::kHeaderBytes];
    if (!read_exact(fd, header, sizeof header)) return std::nullopt;
    ptp::Reader r(header, sizeof header);
    const std::uint32_t length = r.u32("packet length");
    Packet p;
    p.type = r.u32("packet type");
    constexpr std::uint32_t kMaxPacketBytes = 64u * 1024u * 1024u;
    if (length < ptp::kHeaderBytes || length > kMaxPacketBytes) {
        spdlog::warn("event=emulator_bad_packet length={} type={}", length, p.type);
        return std::nullopt;
    }
    p.payload.resize(length - ptp::kHeaderBytes);
    if (!p.payload.empty() && !read_exact(fd, p.payload.data(), p.payload.size())) return std::nullopt;
    return p;
}

// Keeps the emulator's sockets off fds 0-2: libgphoto2's PTP/IP disconnect closes fd 0 (its
// unused jpgfd), which must never be one of ours.
int above_stdio(int fd) {
    if (fd < 0 || fd > 2) return fd;
    const int moved = ::fcntl(fd, F_DUPFD_CLOEXEC, 3);
    ::close(fd);
    return moved;
}

void set_nodelay(int fd) {
    const int one = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
}

std::uint32_t exposure_units(double shutter_s) {
    return static_cast<std::uint32_t>(std::max(1.0, std::round(shutter_s * kExposureUnitsPerSecond)));
}

// A device property with an enumeration form.
struct Property {
    std::uint16_t code = 0;
    std::uint16_t data_type = ptp::kUint16;
    std::vector<std::uint32_t> allowed;
    std::uint32_t factory = 0;
    std::uint32_t current = 0;

    bool allows(std::uint32_t v) const { return std::find(allowed.begin(), allowed.end(), v) != allowed.end(); }
};

void write_value(ptp::Writer& w, std::uint16_t data_type, std::uint32_t value) {
    if (data_type == ptp::kUint32) {
        w.u32(value);
    } else {
        w.u16(static_cast<std::uint16_t>(value));
    }
}

Bytes property_desc(const Property& p) {
    ptp::Writer w;
    w.u16(p.code).u16(p.data_type).u8(1);  // get/set
    write_value(w, p.data_type, p.factory);
    write_value(w, p.data_type, p.current);
    w.u8(2);  // enumeration form
    w.u16(static_cast<std::uint16_t>(p.allowed.size()));
    for (const auto v : p.allowed) write_value(w, p.data_type, v);
    return w.take();
}

struct StoredObject {
    Bytes dng;
    std::string filename;
    std::string capture_date;  // PTP DateTime "YYYYMMDDThhmmss"
    int width_px = 0;
    int height_px = 0;
};

std::string ptp_datetime(UtcTime t) {
    // format_compact_utc gives 20261213T101500Z; PTP wants the same without the zone letter.
    std::string s = format_compact_utc(t);
    if (!s.empty() && s.back() == 'Z') s.pop_back();
    return s;
}

double nearest_in_log(const std::vector<double>& values, double wanted) {
    double best = values.front();
    for (const double v : values) {
        if (std::abs(std::log(v / wanted)) < std::abs(std::log(best / wanted))) best = v;
    }
    return best;
}

}  // namespace

FrameSource test_pattern_source(const TestPattern& pattern) {
    if (pattern.width_px < 2 || pattern.height_px < 2 || pattern.white_level_dn <= pattern.black_level_dn) {
        throw std::invalid_argument("test pattern needs at least 2x2 pixels and white_level_dn > black_level_dn");
    }
    return [pattern](const ExposureSettings& settings) {
        RawFrame frame;
        frame.width_px = pattern.width_px;
        frame.height_px = pattern.height_px;
        frame.black_level_dn = pattern.black_level_dn;
        frame.white_level_dn = pattern.white_level_dn;
        frame.settings = settings;
        frame.camera = {"emulator", "Skyprobe Emulator", "PTP/IP Sky Camera", "SKY00001", true};
        frame.cfa_dn.resize(static_cast<std::size_t>(pattern.width_px) * static_cast<std::size_t>(pattern.height_px));
        const double factor = exposure_factor(settings);
        const double ratio = pattern.high_dn_per_exposure / pattern.low_dn_per_exposure;
        for (int x = 0; x < pattern.width_px; ++x) {
            const double t = static_cast<double>(x) / static_cast<double>(pattern.width_px - 1);
            const double radiance = pattern.low_dn_per_exposure * std::pow(ratio, t);
            const double dn = std::min(static_cast<double>(pattern.white_level_dn),
                                       std::round(pattern.black_level_dn + radiance * factor));
            for (int y = 0; y < pattern.height_px; ++y) {
                frame.cfa_dn[static_cast<std::size_t>(y) * static_cast<std::size_t>(pattern.width_px) +
                             static_cast<std::size_t>(x)] = static_cast<std::uint16_t>(dn);
            }
        }
        return frame;
    };
}

FrameSource simulator_source(const SimulatedCamera& simulator, Clock& clock) {
    return [&simulator, &clock](const ExposureSettings& settings) {
        const UtcTime start = clock.now();
        return simulator.render_frame(settings, start, start + seconds_to_duration(settings.shutter_s));
    };
}

const char* to_string(Fault fault) {
    for (const auto& f : kFaultNames) {
        if (f.fault == fault) return f.name;
    }
    return "unknown";
}

Fault parse_fault(const std::string& name) {
    std::string allowed;
    for (const auto& f : kFaultNames) {
        if (name == f.name) return f.fault;
        allowed += allowed.empty() ? "" : ", ";
        allowed += f.name;
    }
    throw std::invalid_argument("unknown emulator fault '" + name + "': allowed values are " + allowed);
}

std::vector<Fault> all_faults() {
    std::vector<Fault> out;
    for (const auto& f : kFaultNames) out.push_back(f.fault);
    return out;
}

// One initiator connection: its command and event sockets and its open session.
struct Session {
    std::uint32_t number = 0;
    int cmd_fd = -1;
    int evt_fd = -1;
    std::mutex evt_mutex;  // events are written by the capture worker
    bool session_open = false;
    std::atomic<bool> closed{false};
    std::atomic<bool> capture_in_flight{false};
    std::thread capture_worker;

    void shut() {
        closed = true;
        if (cmd_fd >= 0) ::shutdown(cmd_fd, SHUT_RDWR);
        std::lock_guard lock(evt_mutex);
        if (evt_fd >= 0) ::shutdown(evt_fd, SHUT_RDWR);
    }
    ~Session() {
        if (capture_worker.joinable()) capture_worker.join();
        if (cmd_fd >= 0) ::close(cmd_fd);
        if (evt_fd >= 0) ::close(evt_fd);
    }
};

struct PtpIpEmulator::Impl {
    EmulatorOptions options;
    FrameSource source;

    int listen_fd = -1;
    int wake_fd = -1;
    std::uint16_t bound_port = 0;
    std::thread accept_thread;
    // One per accepted connection, with the flag it sets as its last act: the accept loop joins
    // the finished ones, so an initiator that reconnects for days does not pile up dead threads
    // (each holds its stack until joined).
    struct ConnectionThread {
        std::thread thread;
        std::shared_ptr<std::atomic<bool>> done;
    };
    std::vector<ConnectionThread> connection_threads;

    mutable std::mutex mutex;  // everything below
    std::condition_variable cv;
    bool stopping = false;
    std::map<std::uint16_t, Property> properties;
    std::map<std::uint32_t, StoredObject> objects;
    std::uint32_t next_handle = 1;
    std::uint32_t next_session_number = 1;
    std::map<Fault, int> faults;
    EmulatorStats stats;
    std::shared_ptr<Session> current;  // at most one initiator, like a real camera

    Impl(EmulatorOptions o, FrameSource s) : options(std::move(o)), source(std::move(s)) { build_properties(); }

    // --- properties -------------------------------------------------------------------------

    void build_properties() {
        if (options.shutter_speeds_s.empty()) options.shutter_speeds_s = standard_shutter_speeds_s(1.0 / 8000, 30.0);
        if (options.f_numbers.empty()) options.f_numbers = standard_f_numbers(2.8, 22.0);
        if (options.isos.empty()) options.isos = {100, 200, 400, 800, 1600, 3200, 6400};

        Property shutter{ptp::kExposureTime, ptp::kUint32, {}, 0, 0};
        for (const double s : options.shutter_speeds_s) {
            const auto u = exposure_units(s);
            if (!shutter.allows(u)) shutter.allowed.push_back(u);
        }
        std::sort(shutter.allowed.begin(), shutter.allowed.end());
        Property aperture{ptp::kFNumber, ptp::kUint16, {}, 0, 0};
        for (const double f : options.f_numbers) {
            const auto u = static_cast<std::uint32_t>(std::round(f * kFNumberUnits));
            if (!aperture.allows(u)) aperture.allowed.push_back(u);
        }
        std::sort(aperture.allowed.begin(), aperture.allowed.end());
        Property iso{ptp::kExposureIndex, ptp::kUint16, {}, 0, 0};
        for (const int i : options.isos) iso.allowed.push_back(static_cast<std::uint32_t>(i));
        std::sort(iso.allowed.begin(), iso.allowed.end());
        Property program{ptp::kExposureProgramMode, ptp::kUint16, {kProgramManual}, kProgramManual, kProgramManual};
        if (options.aperture_priority) program.allowed.push_back(kProgramAperturePriority);
        Property metering{ptp::kExposureMeteringMode, ptp::kUint16, {}, 2, 2};
        for (std::uint32_t m = 1; m <= kMeteringModes; ++m) metering.allowed.push_back(m);

        const auto nearest = [](const Property& p, std::uint32_t wanted) {
            std::uint32_t best = p.allowed.front();
            for (const auto v : p.allowed) {
                if (std::abs(std::log(double(v) / double(wanted))) < std::abs(std::log(double(best) / double(wanted))))
                    best = v;
            }
            return best;
        };
        shutter.factory = shutter.current = nearest(shutter, exposure_units(options.initial.shutter_s));
        aperture.factory = aperture.current =
            nearest(aperture, static_cast<std::uint32_t>(std::round(options.initial.f_number * kFNumberUnits)));
        iso.factory = iso.current = nearest(iso, static_cast<std::uint32_t>(std::max(1, options.initial.iso)));
        for (auto* p : {&shutter, &aperture, &iso, &program, &metering}) properties[p->code] = *p;
    }

    ExposureSettings settings_locked() const {
        ExposureSettings s;
        s.shutter_s = properties.at(ptp::kExposureTime).current / kExposureUnitsPerSecond;
        s.f_number = properties.at(ptp::kFNumber).current / kFNumberUnits;
        s.iso = static_cast<int>(properties.at(ptp::kExposureIndex).current);
        return s;
    }

    std::vector<double> shutter_list_locked() const {
        std::vector<double> out;
        for (const auto u : properties.at(ptp::kExposureTime).allowed) out.push_back(u / kExposureUnitsPerSecond);
        return out;
    }

    bool take_fault(Fault f) {
        std::lock_guard lock(mutex);
        auto it = faults.find(f);
        if (it == faults.end() || it->second == 0) return false;
        if (it->second > 0) --it->second;
        spdlog::info("event=emulator_fault fault={}", to_string(f));
        return true;
    }

    // Sleeps in real time; false when the emulator or the session is shutting down.
    bool wait_real(double seconds, const Session& session) {
        std::unique_lock lock(mutex);
        const auto until = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                                    std::chrono::duration<double>(std::max(0.0, seconds)));
        return !cv.wait_until(lock, until, [&] { return stopping || session.closed.load(); });
    }

    // --- networking ---------------------------------------------------------------------------

    void start() {
        listen_fd = above_stdio(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0));
        if (listen_fd < 0) throw std::runtime_error(std::string("emulator: socket(): ") + std::strerror(errno));
        const int one = 1;
        ::setsockopt(listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
        sockaddr_in addr{};
        addr.sin_family = AF_INET;
        addr.sin_port = htons(options.port);
        addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        if (::bind(listen_fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(listen_fd, 8) != 0) {
            const std::string why = std::strerror(errno);
            ::close(listen_fd);
            listen_fd = -1;
            throw std::runtime_error("emulator: cannot listen on 127.0.0.1:" + std::to_string(options.port) + ": " +
                                     why);
        }
        socklen_t len = sizeof addr;
        ::getsockname(listen_fd, reinterpret_cast<sockaddr*>(&addr), &len);
        bound_port = ntohs(addr.sin_port);
        wake_fd = above_stdio(::eventfd(0, EFD_CLOEXEC));
        accept_thread = std::thread([this] { accept_loop(); });
        spdlog::info("event=emulator_listening address=127.0.0.1 port={} gphoto2_port=ptpip:127.0.0.1:{}:{}",
                     bound_port, bound_port, bound_port);
    }

    void stop() {
        {
            std::lock_guard lock(mutex);
            if (stopping || listen_fd < 0) return;
            stopping = true;
        }
        cv.notify_all();
        const std::uint64_t one = 1;
        [[maybe_unused]] const auto n = ::write(wake_fd, &one, sizeof one);
        if (accept_thread.joinable()) accept_thread.join();
        std::shared_ptr<Session> session;
        {
            std::lock_guard lock(mutex);
            session = current;
            current.reset();
        }
        if (session) session->shut();
        for (auto& t : connection_threads) {
            if (t.thread.joinable()) t.thread.join();
        }
        connection_threads.clear();
        session.reset();
        ::close(listen_fd);
        ::close(wake_fd);
        listen_fd = wake_fd = -1;
    }

    void accept_loop() {
        while (true) {
            pollfd fds[2] = {{listen_fd, POLLIN, 0}, {wake_fd, POLLIN, 0}};
            if (::poll(fds, 2, -1) < 0) {
                if (errno == EINTR) continue;
                spdlog::error("event=emulator_poll_failed error=\"{}\"", std::strerror(errno));
                return;
            }
            if (fds[1].revents != 0) return;
            if ((fds[0].revents & POLLIN) == 0) continue;
            const int fd = above_stdio(::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC));
            if (fd < 0) continue;
            set_nodelay(fd);
            std::lock_guard lock(mutex);
            if (stopping) {
                ::close(fd);
                return;
            }
            reap_finished_connections();
            auto done = std::make_shared<std::atomic<bool>>(false);
            connection_threads.push_back({std::thread([this, fd, done] {
                                              serve_connection(fd);
                                              *done = true;
                                          }),
                                          done});
        }
    }

    // Joins the connection threads that have finished (called with `mutex` held).
    void reap_finished_connections() {
        const auto finished = [](ConnectionThread& t) {
            if (!*t.done) return false;
            t.thread.join();
            return true;
        };
        connection_threads.erase(std::remove_if(connection_threads.begin(), connection_threads.end(), finished),
                                 connection_threads.end());
    }

    // The first packet decides whether a connection is a command or an event channel.
    void serve_connection(int fd) {
        auto first = read_packet(fd);
        if (!first) {
            ::close(fd);
            return;
        }
        if (first->type == ptp::kInitCommandRequest) {
            serve_command_channel(fd);
        } else if (first->type == ptp::kInitEventRequest) {
            attach_event_channel(fd, *first);
        } else {
            spdlog::warn("event=emulator_unexpected_first_packet type={}", first->type);
            ::close(fd);
        }
    }

    void attach_event_channel(int fd, const Packet& request) {
        ptp::Reader r(request.payload.data(), request.payload.size());
        std::uint32_t number = 0;
        try {
            number = r.u32("InitEventRequest connection number");
        } catch (const ptp::WireError& e) {
            spdlog::warn("event=emulator_bad_init_event error=\"{}\"", e.what());
        }
        std::shared_ptr<Session> session;
        {
            std::lock_guard lock(mutex);
            if (current && current->number == number) session = current;
        }
        if (!session) {
            ptp::Writer w;
            w.u32(ptp::kGeneralError);
            write_all(fd, ptp::packet(ptp::kInitFail, w.data()));
            ::close(fd);
            return;
        }
        std::lock_guard lock(session->evt_mutex);
        if (session->evt_fd >= 0 || session->closed) {
            ::close(fd);
            return;
        }
        session->evt_fd = fd;
        write_all(fd, ptp::packet(ptp::kInitEventAck, {}));
        spdlog::info("event=emulator_event_channel session={}", number);
    }

    void serve_command_channel(int fd) {
        auto session = std::make_shared<Session>();
        session->cmd_fd = fd;
        std::shared_ptr<Session> previous;
        {
            std::lock_guard lock(mutex);
            session->number = next_session_number++;
            previous = current;
            current = session;
            ++stats.connections;
        }
        // A new initiator replaces the old one, as when the host reconnects after a failure.
        if (previous) previous->shut();
        previous.reset();

        ptp::Writer ack;
        ack.u32(session->number);
        for (int i = 0; i < 16; ++i) ack.u8(static_cast<std::uint8_t>(0xA0 + i));  // GUID
        ack.ucs2z(options.friendly_name);
        ack.u32(0x00010000);  // protocol version 1.0
        if (!write_all(fd, ptp::packet(ptp::kInitCommandAck, ack.data()))) return end_session(session);
        spdlog::info("event=emulator_connected session={}", session->number);

        try {
            while (!session->closed) {
                auto p = read_packet(fd);
                if (!p) break;
                if (p->type == ptp::kPing) {
                    write_all(fd, ptp::packet(ptp::kPong, {}));
                    continue;
                }
                if (p->type != ptp::kCmdRequest) {
                    spdlog::warn("event=emulator_unexpected_packet type={}", p->type);
                    continue;
                }
                if (!handle_request(*session, *p)) break;
            }
        } catch (const std::exception& e) {
            spdlog::warn("event=emulator_session_error session={} error=\"{}\"", session->number, e.what());
        }
        end_session(session);
    }

    void end_session(const std::shared_ptr<Session>& session) {
        session->shut();
        {
            std::lock_guard lock(mutex);
            if (current == session) current.reset();
        }
        cv.notify_all();
        spdlog::info("event=emulator_disconnected session={}", session->number);
    }

    // --- one transaction ----------------------------------------------------------------------

    struct Request {
        std::uint16_t code = 0;
        std::uint32_t transaction = 0;
        std::vector<std::uint32_t> params;
        Bytes data;  // the host's data phase, when there is one
    };
    struct Reply {
        std::uint16_t code = ptp::kOk;
        std::vector<std::uint32_t> params;
        std::optional<Bytes> data;
    };

    // Reads the host's data phase: StartData, then Data packets up to an EndData.
    static bool read_host_data(int fd, Bytes& out) {
        auto start = read_packet(fd);
        if (!start || start->type != ptp::kStartData) return false;
        ptp::Reader r(start->payload.data(), start->payload.size());
        r.u32("StartData transaction");
        const std::uint64_t total = r.u64("StartData total length");
        while (out.size() < total) {
            auto piece = read_packet(fd);
            if (!piece || (piece->type != ptp::kData && piece->type != ptp::kEndData)) return false;
            if (piece->payload.size() < 4) return false;
            out.insert(out.end(), piece->payload.begin() + 4, piece->payload.end());
            if (piece->type == ptp::kEndData) break;
        }
        return true;
    }

    // Returns false when the connection must end (fault or I/O failure).
    bool handle_request(Session& session, const Packet& p) {
        ptp::Reader r(p.payload.data(), p.payload.size());
        r.u32("data phase");
        Request req;
        req.code = r.u16("operation code");
        req.transaction = r.u32("transaction id");
        while (r.remaining() >= 4) req.params.push_back(r.u32("parameter"));
        if (req.code == ptp::kSetDevicePropValue && !read_host_data(session.cmd_fd, req.data)) return false;

        std::optional<Reply> reply = dispatch(session, req);
        if (!reply) return false;  // a fault ended the connection mid-transaction
        if (reply->data && !send_data(session, req.transaction, *reply->data, req.code)) return false;
        if (!send_response(session.cmd_fd, req.transaction, *reply)) return false;
        if (req.code == ptp::kInitiateCapture && reply->code == ptp::kOk) start_capture(session, req.transaction);
        return true;
    }

    bool send_response(int fd, std::uint32_t transaction, const Reply& reply) {
        ptp::Writer w;
        w.u16(reply.code).u32(transaction);
        for (const auto v : reply.params) w.u32(v);
        return write_all(fd, ptp::packet(ptp::kCmdResponse, w.data()));
    }

    // The device's data phase. GetObject is where the transfer faults strike.
    bool send_data(Session& session, std::uint32_t transaction, const Bytes& data, std::uint16_t op) {
        const bool is_object = op == ptp::kGetObject;
        if (is_object && options.transfer_s > 0.0) {
            if (!wait_real(options.transfer_s, session)) return false;
        }
        const bool drop = is_object && take_fault(Fault::drop_mid_transfer);
        const bool stall = is_object && !drop && take_fault(Fault::stall_transfer);
        ptp::Writer start;
        start.u32(transaction).u64(data.size());
        if (!write_all(session.cmd_fd, ptp::packet(ptp::kStartData, start.data()))) return false;
        std::size_t offset = 0;
        const std::size_t half = data.size() / 2;
        bool faulted = false;
        do {
            if ((drop || stall) && !faulted && offset >= half) {
                faulted = true;
                if (drop) {
                    spdlog::info("event=emulator_dropped_connection at_byte={} of={}", offset, data.size());
                    return false;
                }
                spdlog::info("event=emulator_stalled at_byte={} of={} seconds={}", offset, data.size(),
                             options.stall_s);
                if (!wait_real(options.stall_s, session)) return false;
            }
            const std::size_t chunk = std::min(kChunkBytes, data.size() - offset);
            // Faulting transfers cut at half, so the first piece ends there.
            const std::size_t piece =
                (drop || stall) && !faulted && offset < half ? std::min(chunk, half - offset) : chunk;
            const bool last = offset + piece >= data.size();
            ptp::Writer w;
            w.u32(transaction);
            Bytes payload = w.take();
            payload.insert(payload.end(), data.begin() + static_cast<std::ptrdiff_t>(offset),
                           data.begin() + static_cast<std::ptrdiff_t>(offset + piece));
            if (!write_all(session.cmd_fd, ptp::packet(last ? ptp::kEndData : ptp::kData, payload))) return false;
            offset += piece;
        } while (offset < data.size());
        if (is_object) {
            std::lock_guard lock(mutex);
            ++stats.downloads;
            stats.last_transfer_delay_s = options.transfer_s;
        }
        return true;
    }

    std::optional<Reply> dispatch(Session& session, const Request& req) {
        const auto param = [&](std::size_t i) { return i < req.params.size() ? req.params[i] : 0u; };
        if (req.code == ptp::kGetDeviceInfo) return Reply{ptp::kOk, {}, device_info()};
        if (req.code == ptp::kOpenSession) {
            if (session.session_open) return Reply{ptp::kSessionAlreadyOpen, {}, {}};
            session.session_open = true;
            return Reply{};
        }
        if (!session.session_open) return Reply{ptp::kSessionNotOpen, {}, {}};
        switch (req.code) {
            case ptp::kCloseSession:
                session.session_open = false;
                return Reply{};
            case ptp::kGetStorageIDs: {
                ptp::Writer w;
                w.array32({ptp::kStorageId});
                return Reply{ptp::kOk, {}, w.take()};
            }
            case ptp::kGetStorageInfo:
                if (param(0) != ptp::kStorageId) return Reply{ptp::kInvalidStorageId, {}, {}};
                return Reply{ptp::kOk, {}, storage_info()};
            case ptp::kGetNumObjects: {
                std::lock_guard lock(mutex);
                return Reply{ptp::kOk, {static_cast<std::uint32_t>(objects.size())}, {}};
            }
            case ptp::kGetObjectHandles:
                return object_handles(param(0));
            case ptp::kGetObjectInfo:
                return object_info(param(0));
            case ptp::kGetObject:
                return object_data(param(0));
            case ptp::kDeleteObject:
                return delete_object(param(0));
            case ptp::kGetDevicePropDesc:
            case ptp::kGetDevicePropValue:
                return property_read(req.code, static_cast<std::uint16_t>(param(0)));
            case ptp::kSetDevicePropValue:
                return property_write(static_cast<std::uint16_t>(param(0)), req.data);
            case ptp::kInitiateCapture:
                return initiate_capture(session);
            default:
                return Reply{ptp::kOperationNotSupported, {}, {}};
        }
    }

    Bytes device_info() const {
        ptp::Writer w;
        w.u16(100).u32(0).u16(0).string("").u16(0);  // PTP 1.00, no vendor extension
        w.array16({ptp::kGetDeviceInfo, ptp::kOpenSession, ptp::kCloseSession, ptp::kGetStorageIDs,
                   ptp::kGetStorageInfo, ptp::kGetNumObjects, ptp::kGetObjectHandles, ptp::kGetObjectInfo,
                   ptp::kGetObject, ptp::kDeleteObject, ptp::kInitiateCapture, ptp::kGetDevicePropDesc,
                   ptp::kGetDevicePropValue, ptp::kSetDevicePropValue});
        w.array16({ptp::kObjectAdded, ptp::kCaptureComplete});
        w.array16({ptp::kExposureMeteringMode, ptp::kFNumber, ptp::kExposureTime, ptp::kExposureProgramMode,
                   ptp::kExposureIndex});
        w.array16({ptp::kFormatDng});
        w.array16({ptp::kFormatDng});
        w.string(options.manufacturer).string(options.model).string("1.0").string(options.serial);
        return w.take();
    }

    Bytes storage_info() const {
        std::uint64_t used = 0;
        {
            std::lock_guard lock(mutex);
            for (const auto& [handle, object] : objects) used += object.dng.size();
        }
        constexpr std::uint64_t kCapacityBytes = 32ull << 30;
        ptp::Writer w;
        w.u16(0x0004).u16(0x0002).u16(0x0000);  // removable RAM, generic hierarchical, read-write
        w.u64(kCapacityBytes).u64(kCapacityBytes - std::min(used, kCapacityBytes)).u32(0xFFFFFFFF);
        w.string("Emulated card").string("SKYPROBE");
        return w.take();
    }

    Reply object_handles(std::uint32_t storage) const {
        if (storage != 0xFFFFFFFF && storage != 0 && storage != ptp::kStorageId)
            return Reply{ptp::kInvalidStorageId, {}, {}};
        std::vector<std::uint32_t> handles;
        {
            std::lock_guard lock(mutex);
            for (const auto& [handle, object] : objects) handles.push_back(handle);
        }
        ptp::Writer w;
        w.array32(handles);  // every object sits in the root folder
        return Reply{ptp::kOk, {}, w.take()};
    }

    Reply object_info(std::uint32_t handle) const {
        std::lock_guard lock(mutex);
        const auto it = objects.find(handle);
        if (it == objects.end()) return Reply{ptp::kInvalidObjectHandle, {}, {}};
        const StoredObject& o = it->second;
        ptp::Writer w;
        w.u32(ptp::kStorageId).u16(ptp::kFormatDng).u16(0).u32(static_cast<std::uint32_t>(o.dng.size()));
        w.u16(0).u32(0).u32(0).u32(0);  // no thumbnail
        w.u32(static_cast<std::uint32_t>(o.width_px)).u32(static_cast<std::uint32_t>(o.height_px)).u32(16);
        w.u32(0).u16(0).u32(0).u32(0);  // parent: root; not an association; sequence 0
        w.string(o.filename).string(o.capture_date).string(o.capture_date).string("");
        return Reply{ptp::kOk, {}, w.take()};
    }

    Reply object_data(std::uint32_t handle) const {
        std::lock_guard lock(mutex);
        const auto it = objects.find(handle);
        if (it == objects.end()) return Reply{ptp::kInvalidObjectHandle, {}, {}};
        return Reply{ptp::kOk, {}, it->second.dng};
    }

    Reply delete_object(std::uint32_t handle) {
        std::lock_guard lock(mutex);
        if (handle == 0xFFFFFFFF) {
            stats.deletes += static_cast<int>(objects.size());
            objects.clear();
        } else if (objects.erase(handle) == 0) {
            return Reply{ptp::kInvalidObjectHandle, {}, {}};
        } else {
            ++stats.deletes;
        }
        stats.objects_on_card = static_cast<int>(objects.size());
        return Reply{};
    }

    Reply property_read(std::uint16_t op, std::uint16_t code) const {
        std::lock_guard lock(mutex);
        const auto it = properties.find(code);
        if (it == properties.end()) return Reply{ptp::kDevicePropNotSupported, {}, {}};
        if (op == ptp::kGetDevicePropDesc) return Reply{ptp::kOk, {}, property_desc(it->second)};
        ptp::Writer w;
        write_value(w, it->second.data_type, it->second.current);
        return Reply{ptp::kOk, {}, w.take()};
    }

    Reply property_write(std::uint16_t code, const Bytes& data) {
        std::uint32_t value = 0;
        {
            std::lock_guard lock(mutex);
            const auto it = properties.find(code);
            if (it == properties.end()) return Reply{ptp::kDevicePropNotSupported, {}, {}};
            ptp::Reader r(data.data(), data.size());
            value = it->second.data_type == ptp::kUint32 ? r.u32("property value") : r.u16("property value");
            if (!it->second.allows(value)) {
                spdlog::info("event=emulator_property_invalid code=0x{:04x} value={}", code, value);
                return Reply{ptp::kInvalidDevicePropValue, {}, {}};
            }
        }
        if (take_fault(Fault::refuse_property)) return Reply{ptp::kInvalidDevicePropValue, {}, {}};
        if (take_fault(Fault::ignore_property)) return Reply{};
        std::lock_guard lock(mutex);
        properties[code].current = value;
        spdlog::debug("event=emulator_property_set code=0x{:04x} value={}", code, value);
        return Reply{};
    }

    Reply initiate_capture(Session& session) {
        if (session.capture_in_flight || take_fault(Fault::device_busy)) {
            std::lock_guard lock(mutex);
            ++stats.busy_answers;
            return Reply{ptp::kDeviceBusy, {}, {}};
        }
        return Reply{};
    }

    // --- capture ----------------------------------------------------------------------------

    void start_capture(Session& session, std::uint32_t transaction) {
        if (session.capture_worker.joinable()) session.capture_worker.join();
        session.capture_in_flight = true;
        session.capture_worker = std::thread([this, &session, transaction] {
            try {
                run_capture(session, transaction);
            } catch (const std::exception& e) {
                spdlog::error("event=emulator_capture_failed error=\"{}\"", e.what());
            }
            session.capture_in_flight = false;
        });
    }

    // Aperture priority: a test frame at the current shutter, then the listed shutter that puts
    // the frame's mean at mid-grey.
    ExposureSettings meter(ExposureSettings s) {
        const RawFrame test = source(s);
        const double mean = test.mean_dn_above_black();
        const double target = kMeteringTargetFraction * (test.white_level_dn - test.black_level_dn);
        std::lock_guard lock(mutex);
        const auto shutters = shutter_list_locked();
        s.shutter_s = mean > 0.0 ? nearest_in_log(shutters, s.shutter_s * target / mean) : shutters.back();
        properties[ptp::kExposureTime].current = exposure_units(s.shutter_s);
        return s;
    }

    void run_capture(Session& session, std::uint32_t transaction) {
        const auto began = SteadyClock::now();
        ExposureSettings settings;
        bool aperture_priority = false;
        {
            std::lock_guard lock(mutex);
            settings = settings_locked();
            aperture_priority = properties.at(ptp::kExposureProgramMode).current == kProgramAperturePriority;
        }
        if (aperture_priority && !take_fault(Fault::av_not_metered)) settings = meter(settings);
        if (!wait_real(settings.shutter_s * options.real_seconds_per_exposure_second, session)) return;
        const RawFrame frame = source(settings);
        StoredObject object;
        object.dng = encode_dng(frame);
        object.width_px = frame.width_px;
        object.height_px = frame.height_px;
        object.capture_date = ptp_datetime(frame.exposure_start);
        std::uint32_t handle = 0;
        {
            std::lock_guard lock(mutex);
            handle = next_handle++;
            char name[32];
            std::snprintf(name, sizeof name, "SKY_%04u.DNG", handle % 10000);
            object.filename = name;
            objects[handle] = std::move(object);
            ++stats.captures;
            stats.objects_on_card = static_cast<int>(objects.size());
            stats.last_settings = settings;
            stats.last_capture_emulator_s = std::chrono::duration<double>(SteadyClock::now() - began).count();
        }
        spdlog::debug("event=emulator_captured handle={} f_number={} shutter_s={} iso={}", handle, settings.f_number,
                      settings.shutter_s, settings.iso);
        send_event(session, ptp::kObjectAdded, transaction, {handle});
        if (take_fault(Fault::no_capture_complete)) return;
        send_event(session, ptp::kCaptureComplete, transaction, {});
    }

    void send_event(Session& session, std::uint16_t code, std::uint32_t transaction,
                    const std::vector<std::uint32_t>& params) {
        ptp::Writer w;
        w.u16(code).u32(transaction);
        for (const auto v : params) w.u32(v);
        std::lock_guard lock(session.evt_mutex);
        if (session.evt_fd < 0 || session.closed) return;
        write_all(session.evt_fd, ptp::packet(ptp::kEvent, w.data()));
    }
};

PtpIpEmulator::PtpIpEmulator(EmulatorOptions options, FrameSource source)
    : impl_(std::make_unique<Impl>(std::move(options), std::move(source))) {
    if (!impl_->source) throw std::invalid_argument("PtpIpEmulator needs a frame source");
}

PtpIpEmulator::~PtpIpEmulator() { stop(); }

void PtpIpEmulator::start() { impl_->start(); }
void PtpIpEmulator::stop() { impl_->stop(); }
std::uint16_t PtpIpEmulator::port() const { return impl_->bound_port; }

std::string PtpIpEmulator::gphoto2_port() const {
    return "ptpip:127.0.0.1:" + std::to_string(port()) + ":" + std::to_string(port());
}

void PtpIpEmulator::inject(Fault fault, int times) {
    std::lock_guard lock(impl_->mutex);
    impl_->faults[fault] = times;
}

void PtpIpEmulator::clear_faults() {
    std::lock_guard lock(impl_->mutex);
    impl_->faults.clear();
}

void PtpIpEmulator::disconnect() {
    std::shared_ptr<Session> session;
    {
        std::lock_guard lock(impl_->mutex);
        session = impl_->current;
    }
    if (session) session->shut();
    impl_->cv.notify_all();
}

void PtpIpEmulator::turn_dials(const ExposureSettings& settings) {
    std::lock_guard lock(impl_->mutex);
    const auto set = [&](std::uint16_t code, std::uint32_t value, const char* what) {
        Property& p = impl_->properties.at(code);
        if (!p.allows(value))
            throw std::invalid_argument(std::string("the emulator lists no ") + what + " " + std::to_string(value) +
                                        " (PTP units)");
        p.current = value;
    };
    set(ptp::kExposureTime, exposure_units(settings.shutter_s), "ExposureTime");
    set(ptp::kFNumber, static_cast<std::uint32_t>(std::round(settings.f_number * kFNumberUnits)), "FNumber");
    set(ptp::kExposureIndex, static_cast<std::uint32_t>(settings.iso), "ExposureIndex");
}

EmulatorStats PtpIpEmulator::stats() const {
    std::lock_guard lock(impl_->mutex);
    return impl_->stats;
}

ExposureSettings PtpIpEmulator::current_settings() const {
    std::lock_guard lock(impl_->mutex);
    return impl_->settings_locked();
}

CameraCapabilities PtpIpEmulator::capabilities() const {
    std::lock_guard lock(impl_->mutex);
    CameraCapabilities caps;
    caps.shutter_speeds_s = impl_->shutter_list_locked();
    for (const auto u : impl_->properties.at(ptp::kFNumber).allowed) caps.f_numbers.push_back(u / kFNumberUnits);
    for (const auto u : impl_->properties.at(ptp::kExposureIndex).allowed) caps.isos.push_back(static_cast<int>(u));
    caps.aperture_priority = impl_->options.aperture_priority;
    return caps;
}

}  // namespace skyprobe::emulator
