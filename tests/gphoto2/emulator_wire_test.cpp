// The PTP/IP emulator on its own, without libgphoto2: the wire encoding, and a minimal raw-socket
// initiator in this file that does the handshake, transactions and captures, and meets each fault
// on demand exactly as the wire shows it.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/ptpip_emulator.hpp"
#include "skyprobe/capture/ptpip_wire.hpp"
#include "emulator_fixture.hpp"

namespace skyprobe::test {
namespace {

namespace ptp = emulator::ptp;
using Bytes = std::vector<std::uint8_t>;
using emulator::Fault;

// --- wire encoding ---------------------------------------------------------------------------

TEST(PtpIpWire, FieldsAreLittleEndian) {
    ptp::Writer w;
    w.u8(0x01).u16(0x0203).u32(0x04050607).u64(0x08090A0B0C0D0E0FULL);
    const Bytes expected{0x01, 0x03, 0x02, 0x07, 0x06, 0x05, 0x04, 0x0F, 0x0E, 0x0D, 0x0C, 0x0B, 0x0A, 0x09, 0x08};
    EXPECT_EQ(w.data(), expected);
    ptp::Reader r(w.data().data() + 1, w.data().size() - 1);
    EXPECT_EQ(r.u16("a"), 0x0203);
    EXPECT_EQ(r.u32("b"), 0x04050607u);
    EXPECT_EQ(r.u64("c"), 0x08090A0B0C0D0E0FULL);
    EXPECT_EQ(r.remaining(), 0u);
}

TEST(PtpIpWire, PtpStringsCountTheirNulAndEmptyIsOneByte) {
    ptp::Writer w;
    w.string("Ab");
    EXPECT_EQ(w.data(), (Bytes{3, 'A', 0, 'b', 0, 0, 0}));  // 3 UCS-2 characters: A, b, NUL
    ptp::Writer empty;
    empty.string("");
    EXPECT_EQ(empty.data(), Bytes{0});
    ptp::Writer z;
    z.ucs2z("Hi");  // InitCommandAck's friendly name: no count, NUL-terminated
    EXPECT_EQ(z.data(), (Bytes{'H', 0, 'i', 0, 0, 0}));
    EXPECT_THROW(ptp::Writer().string(std::string(255, 'x')), ptp::WireError);
}

TEST(PtpIpWire, ArraysAndPacketsCarryTheirLength) {
    ptp::Writer w;
    w.array16({0x1001, 0x1002});
    EXPECT_EQ(w.data(), (Bytes{2, 0, 0, 0, 0x01, 0x10, 0x02, 0x10}));
    const Bytes p = ptp::packet(ptp::kPing, {0xAA});
    EXPECT_EQ(p, (Bytes{9, 0, 0, 0, ptp::kPing, 0, 0, 0, 0xAA}));
}

TEST(PtpIpWire, ReadingPastTheEndNamesTheField) {
    const Bytes b{1, 2, 3};
    ptp::Reader r(b.data(), b.size());
    try {
        r.u32("transaction id");
        FAIL() << "read 4 bytes out of 3";
    } catch (const ptp::WireError& e) {
        EXPECT_NE(std::string(e.what()).find("transaction id"), std::string::npos) << e.what();
    }
}

// --- a raw PTP/IP initiator --------------------------------------------------------------------

struct Packet {
    std::uint32_t type = 0;
    Bytes payload;
};

struct Response {
    std::uint16_t code = 0;
    std::vector<std::uint32_t> params;
    Bytes data;              // the device's data phase, if any
    bool complete = true;    // false: the connection ended before the response
    std::uint64_t announced_bytes = 0;  // StartData's total length
};

class RawInitiator {
public:
    explicit RawInitiator(std::uint16_t port) : port_(port) {}
    ~RawInitiator() {
        for (const int fd : {cmd_, evt_}) {
            if (fd >= 0) ::close(fd);
        }
    }
    RawInitiator(const RawInitiator&) = delete;
    RawInitiator& operator=(const RawInitiator&) = delete;

    // InitCommandRequest/Ack, then InitEventRequest/Ack on a second connection to the same port.
    void handshake() {
        cmd_ = connect_socket();
        ptp::Writer req;
        for (int i = 0; i < 16; ++i) req.u8(static_cast<std::uint8_t>(i));  // GUID
        req.ucs2z("raw test").u32(0x00010000);
        send(cmd_, ptp::packet(ptp::kInitCommandRequest, req.data()));
        const auto ack = read_packet(cmd_);
        ASSERT_TRUE(ack);
        ASSERT_EQ(ack->type, ptp::kInitCommandAck);
        ptp::Reader r(ack->payload.data(), ack->payload.size());
        connection_number = r.u32("connection number");
        r.skip(16, "GUID");
        friendly_name = read_ucs2z(r);
        version = r.u32("protocol version");

        evt_ = connect_socket();
        ptp::Writer ereq;
        ereq.u32(connection_number);
        send(evt_, ptp::packet(ptp::kInitEventRequest, ereq.data()));
        const auto eack = read_packet(evt_);
        ASSERT_TRUE(eack);
        EXPECT_EQ(eack->type, ptp::kInitEventAck);
    }

    // One transaction; `data_out` is the host's data phase (SetDevicePropValue).
    Response transact(std::uint16_t op, const std::vector<std::uint32_t>& params = {},
                      const std::optional<Bytes>& data_out = std::nullopt) {
        const std::uint32_t tid = ++transaction_;
        ptp::Writer w;
        w.u32(data_out ? 2 : 1).u16(op).u32(tid);
        for (const auto p : params) w.u32(p);
        send(cmd_, ptp::packet(ptp::kCmdRequest, w.data()));
        if (data_out) {
            ptp::Writer start;
            start.u32(tid).u64(data_out->size());
            send(cmd_, ptp::packet(ptp::kStartData, start.data()));
            ptp::Writer end;
            end.u32(tid).bytes(*data_out);
            send(cmd_, ptp::packet(ptp::kEndData, end.data()));
        }
        Response out;
        while (true) {
            const auto p = read_packet(cmd_);
            if (!p) {
                out.complete = false;
                return out;
            }
            ptp::Reader r(p->payload.data(), p->payload.size());
            if (p->type == ptp::kStartData) {
                EXPECT_EQ(r.u32("StartData transaction"), tid);
                out.announced_bytes = r.u64("StartData length");
            } else if (p->type == ptp::kData || p->type == ptp::kEndData) {
                EXPECT_EQ(r.u32("data transaction"), tid);
                out.data.insert(out.data.end(), r.here(), r.here() + r.remaining());
            } else if (p->type == ptp::kCmdResponse) {
                out.code = r.u16("response code");
                EXPECT_EQ(r.u32("response transaction"), tid);
                while (r.remaining() >= 4) out.params.push_back(r.u32("parameter"));
                return out;
            } else {
                ADD_FAILURE() << "unexpected packet type " << p->type;
            }
        }
    }

    // The next event, or nothing within `timeout_ms`.
    std::optional<std::pair<std::uint16_t, std::vector<std::uint32_t>>> next_event(int timeout_ms) {
        if (!readable(evt_, timeout_ms)) return std::nullopt;
        const auto p = read_packet(evt_);
        if (!p || p->type != ptp::kEvent) return std::nullopt;
        ptp::Reader r(p->payload.data(), p->payload.size());
        const std::uint16_t code = r.u16("event code");
        r.u32("event transaction");
        std::vector<std::uint32_t> params;
        while (r.remaining() >= 4) params.push_back(r.u32("event parameter"));
        return std::make_pair(code, params);
    }

    std::uint32_t connection_number = 0;
    std::string friendly_name;
    std::uint32_t version = 0;

    static bool readable(int fd, int timeout_ms) {
        pollfd p{fd, POLLIN, 0};
        return ::poll(&p, 1, timeout_ms) == 1;
    }

    static std::optional<Packet> read_packet(int fd) {
        std::uint8_t header[ptp::kHeaderBytes];
        if (!read_exact(fd, header, sizeof header)) return std::nullopt;
        ptp::Reader r(header, sizeof header);
        const std::uint32_t length = r.u32("length");
        Packet p;
        p.type = r.u32("type");
        if (length < ptp::kHeaderBytes) return std::nullopt;
        p.payload.resize(length - ptp::kHeaderBytes);
        if (!p.payload.empty() && !read_exact(fd, p.payload.data(), p.payload.size())) return std::nullopt;
        return p;
    }

private:
    int connect_socket() const {
        const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        timeval five_s{5, 0};  // a test never hangs on a silent emulator
        ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &five_s, sizeof five_s);
        sockaddr_in addr{};
        addr.sin_family = AF_INET;
        addr.sin_port = htons(port_);
        addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
            ADD_FAILURE() << "connect to 127.0.0.1:" << port_ << ": " << std::strerror(errno);
        }
        return fd;
    }
    static void send(int fd, const Bytes& b) {
        ASSERT_EQ(::send(fd, b.data(), b.size(), MSG_NOSIGNAL), static_cast<ssize_t>(b.size()));
    }
    static bool read_exact(int fd, std::uint8_t* out, std::size_t n) {
        std::size_t got = 0;
        while (got < n) {
            const ssize_t r = ::recv(fd, out + got, n - got, 0);
            if (r <= 0) return false;
            got += static_cast<std::size_t>(r);
        }
        return true;
    }
    static std::string read_ucs2z(ptp::Reader& r) {
        std::string s;
        while (true) {
            const std::uint16_t c = r.u16("UCS-2 character");
            if (c == 0) return s;
            s.push_back(static_cast<char>(c));
        }
    }

    std::uint16_t port_;
    int cmd_ = -1;
    int evt_ = -1;
    std::uint32_t transaction_ = 0;
};

class RawEmulatorTest : public ::testing::Test {
protected:
    void SetUp() override {
        emulator::EmulatorOptions o = fast_emulator_options();
        o.stall_s = 0.6;
        emulator_ = std::make_unique<emulator::PtpIpEmulator>(o, emulator::test_pattern_source({}));
        emulator_->start();
        host_ = std::make_unique<RawInitiator>(emulator_->port());
        host_->handshake();
        ASSERT_EQ(host_->transact(ptp::kOpenSession, {1}).code, ptp::kOk);
    }
    void TearDown() override { emulator_->stop(); }

    // InitiateCapture, then the ObjectAdded event's handle.
    std::uint32_t capture() {
        EXPECT_EQ(host_->transact(ptp::kInitiateCapture, {0, 0}).code, ptp::kOk);
        const auto added = host_->next_event(5000);
        EXPECT_TRUE(added);
        if (!added) return 0;
        EXPECT_EQ(added->first, ptp::kObjectAdded);
        return added->second.empty() ? 0 : added->second.front();
    }

    std::unique_ptr<emulator::PtpIpEmulator> emulator_;
    std::unique_ptr<RawInitiator> host_;
};

TEST_F(RawEmulatorTest, HandshakeNamesTheCameraAndTheProtocolVersion) {
    EXPECT_GE(host_->connection_number, 1u);
    EXPECT_EQ(host_->friendly_name, "Skyprobe Emulator");
    EXPECT_EQ(host_->version, 0x00010000u);
    EXPECT_EQ(emulator_->stats().connections, 1);
}

TEST_F(RawEmulatorTest, AnEventChannelForAnUnknownConnectionIsRefused) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(emulator_->port());
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
    ptp::Writer w;
    w.u32(host_->connection_number + 99);
    const Bytes req = ptp::packet(ptp::kInitEventRequest, w.data());
    ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
    const auto answer = RawInitiator::read_packet(fd);
    ASSERT_TRUE(answer);
    EXPECT_EQ(answer->type, ptp::kInitFail);
    ::close(fd);
}

TEST_F(RawEmulatorTest, DeviceInfoIsVendorNeutral) {
    const Response r = host_->transact(ptp::kGetDeviceInfo);
    ASSERT_EQ(r.code, ptp::kOk);
    ptp::Reader info(r.data.data(), r.data.size());
    EXPECT_EQ(info.u16("StandardVersion"), 100);
    EXPECT_EQ(info.u32("VendorExtensionID"), 0u);  // no Canon/Nikon/Fuji code paths in libgphoto2
}

TEST_F(RawEmulatorTest, ACaptureIsAddedCompletedDownloadedAndDeleted) {
    const std::uint32_t handle = capture();
    const auto complete = host_->next_event(5000);
    ASSERT_TRUE(complete);
    EXPECT_EQ(complete->first, ptp::kCaptureComplete);
    const Response object = host_->transact(ptp::kGetObject, {handle});
    ASSERT_EQ(object.code, ptp::kOk);
    EXPECT_EQ(object.data.size(), object.announced_bytes);
    ASSERT_GE(object.data.size(), 4u);
    EXPECT_EQ(std::string(object.data.begin(), object.data.begin() + 2), "II");  // a little-endian TIFF/DNG
    EXPECT_EQ(host_->transact(ptp::kDeleteObject, {handle}).code, ptp::kOk);
    EXPECT_EQ(host_->transact(ptp::kGetObject, {handle}).code, ptp::kInvalidObjectHandle);
    EXPECT_EQ(emulator_->stats().objects_on_card, 0);
}

TEST_F(RawEmulatorTest, PropertiesAreSetAndReadBack) {
    ptp::Writer v;
    v.u16(560);  // f/5.6 in PTP's 0.01 units
    EXPECT_EQ(host_->transact(ptp::kSetDevicePropValue, {ptp::kFNumber}, v.data()).code, ptp::kOk);
    const Response r = host_->transact(ptp::kGetDevicePropValue, {ptp::kFNumber});
    ASSERT_EQ(r.code, ptp::kOk);
    ptp::Reader value(r.data.data(), r.data.size());
    EXPECT_EQ(value.u16("FNumber"), 560);
    ptp::Writer unlisted;
    unlisted.u16(561);
    EXPECT_EQ(host_->transact(ptp::kSetDevicePropValue, {ptp::kFNumber}, unlisted.data()).code,
              ptp::kInvalidDevicePropValue);
}

TEST_F(RawEmulatorTest, FaultDropMidTransferClosesTheConnectionHalfWay) {
    const std::uint32_t handle = capture();
    host_->next_event(5000);  // CaptureComplete
    emulator_->inject(Fault::drop_mid_transfer);
    const Response r = host_->transact(ptp::kGetObject, {handle});
    EXPECT_FALSE(r.complete);
    EXPECT_GT(r.announced_bytes, 0u);
    EXPECT_LT(r.data.size(), r.announced_bytes);
    EXPECT_GE(r.data.size(), r.announced_bytes / 2 - ptp::kHeaderBytes);
}

TEST_F(RawEmulatorTest, FaultNoCaptureCompleteSendsOnlyObjectAdded) {
    emulator_->inject(Fault::no_capture_complete);
    const std::uint32_t handle = capture();
    EXPECT_GT(handle, 0u);
    // CaptureComplete would follow ObjectAdded at once; half a second of silence says it never comes.
    EXPECT_FALSE(host_->next_event(500));
    EXPECT_EQ(host_->transact(ptp::kGetObject, {handle}).code, ptp::kOk);  // the object itself is there
}

TEST_F(RawEmulatorTest, FaultDeviceBusyAnswersBusyAndCapturesNothing) {
    emulator_->inject(Fault::device_busy);
    EXPECT_EQ(host_->transact(ptp::kInitiateCapture, {0, 0}).code, ptp::kDeviceBusy);
    EXPECT_FALSE(host_->next_event(200));
    EXPECT_EQ(emulator_->stats().busy_answers, 1);
    EXPECT_EQ(emulator_->stats().captures, 0);
    EXPECT_GT(capture(), 0u);  // the fault was for one occasion
}

TEST_F(RawEmulatorTest, FaultStallTransferGoesSilentHalfWayThenFinishes) {
    const std::uint32_t handle = capture();
    host_->next_event(5000);
    emulator_->inject(Fault::stall_transfer);
    const Response r = host_->transact(ptp::kGetObject, {handle});  // waits out the 0.6 s stall
    EXPECT_TRUE(r.complete);
    EXPECT_EQ(r.code, ptp::kOk);
    EXPECT_EQ(r.data.size(), r.announced_bytes);
    EXPECT_EQ(emulator_->stats().downloads, 1);
}

TEST_F(RawEmulatorTest, FaultRefuseAndIgnoreProperty) {
    ptp::Writer iso;
    iso.u16(400);
    emulator_->inject(Fault::refuse_property);
    EXPECT_EQ(host_->transact(ptp::kSetDevicePropValue, {ptp::kExposureIndex}, iso.data()).code,
              ptp::kInvalidDevicePropValue);
    EXPECT_EQ(emulator_->current_settings().iso, 100);
    emulator_->inject(Fault::ignore_property);
    EXPECT_EQ(host_->transact(ptp::kSetDevicePropValue, {ptp::kExposureIndex}, iso.data()).code, ptp::kOk);
    EXPECT_EQ(emulator_->current_settings().iso, 100);  // acknowledged, not applied
    EXPECT_EQ(host_->transact(ptp::kSetDevicePropValue, {ptp::kExposureIndex}, iso.data()).code, ptp::kOk);
    EXPECT_EQ(emulator_->current_settings().iso, 400);
}

TEST(EmulatorFaults, NamesParseBackAndUnknownNamesListTheAllowedOnes) {
    for (const Fault f : emulator::all_faults()) EXPECT_EQ(emulator::parse_fault(emulator::to_string(f)), f);
    try {
        emulator::parse_fault("melt");
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("stall_transfer"), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace skyprobe::test
