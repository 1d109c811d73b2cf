// PTP (ISO 15740) and PTP/IP (CIPA DC-005) wire format: the codes the emulator speaks and
// little-endian packing of datasets and packets.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace skyprobe::emulator::ptp {

// PTP/IP packet types.
enum PacketType : std::uint32_t {
    kInitCommandRequest = 1,
    kInitCommandAck = 2,
    kInitEventRequest = 3,
    kInitEventAck = 4,
    kInitFail = 5,
    kCmdRequest = 6,
    kCmdResponse = 7,
    kEvent = 8,
    kStartData = 9,
    kData = 10,
    kCancel = 11,
    kEndData = 12,
    kPing = 13,
    kPong = 14,
};
constexpr std::size_t kHeaderBytes = 8;  // length u32 + type u32

// Operation codes.
enum Operation : std::uint16_t {
    kGetDeviceInfo = 0x1001,
    kOpenSession = 0x1002,
    kCloseSession = 0x1003,
    kGetStorageIDs = 0x1004,
    kGetStorageInfo = 0x1005,
    kGetNumObjects = 0x1006,
    kGetObjectHandles = 0x1007,
    kGetObjectInfo = 0x1008,
    kGetObject = 0x1009,
    kDeleteObject = 0x100B,
    kInitiateCapture = 0x100E,
    kGetDevicePropDesc = 0x1014,
    kGetDevicePropValue = 0x1015,
    kSetDevicePropValue = 0x1016,
};

// Response codes.
enum Response : std::uint16_t {
    kOk = 0x2001,
    kGeneralError = 0x2002,
    kSessionNotOpen = 0x2003,
    kOperationNotSupported = 0x2005,
    kInvalidStorageId = 0x2008,
    kInvalidObjectHandle = 0x2009,
    kDevicePropNotSupported = 0x200A,
    kDeviceBusy = 0x2019,
    kInvalidParameter = 0x201D,
    kInvalidDevicePropValue = 0x201C,
    kSessionAlreadyOpen = 0x201E,
};

// Event codes.
enum EventCode : std::uint16_t {
    kObjectAdded = 0x4002,
    kDevicePropChanged = 0x4006,
    kCaptureComplete = 0x400D,
};

// Device property codes.
enum PropertyCode : std::uint16_t {
    kExposureMeteringMode = 0x500B,
    kFNumber = 0x5007,
    kExposureTime = 0x500D,
    kExposureProgramMode = 0x500E,
    kExposureIndex = 0x500F,
};

// Data type codes.
enum DataType : std::uint16_t { kUint16 = 0x0004, kUint32 = 0x0006 };

constexpr std::uint16_t kFormatDng = 0x3811;
constexpr std::uint16_t kFormatUndefined = 0x3000;
constexpr std::uint32_t kStorageId = 0x00010001;

class WireError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// Appends little-endian fields.
class Writer {
public:
    Writer& u8(std::uint8_t v);
    Writer& u16(std::uint16_t v);
    Writer& u32(std::uint32_t v);
    Writer& u64(std::uint64_t v);
    // A PTP string: a count of UCS-2 characters including the terminating NUL, then the
    // characters; an empty string is the single count byte 0.
    Writer& string(const std::string& ascii);
    // Counted arrays (u32 count, then elements).
    Writer& array16(const std::vector<std::uint16_t>& values);
    Writer& array32(const std::vector<std::uint32_t>& values);
    Writer& bytes(const std::vector<std::uint8_t>& data);
    // A NUL-terminated UCS-2 string without a count, as in InitCommandAck's friendly name.
    Writer& ucs2z(const std::string& ascii);
    const std::vector<std::uint8_t>& data() const { return data_; }
    std::vector<std::uint8_t> take() { return std::move(data_); }

private:
    std::vector<std::uint8_t> data_;
};

// Reads little-endian fields; running off the end is a WireError naming the field.
class Reader {
public:
    Reader(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
    std::uint16_t u16(const char* what);
    std::uint32_t u32(const char* what);
    std::uint64_t u64(const char* what);
    std::size_t remaining() const { return size_ - offset_; }
    const std::uint8_t* here() const { return data_ + offset_; }
    void skip(std::size_t n, const char* what);

private:
    void need(std::size_t n, const char* what) const;
    const std::uint8_t* data_;
    std::size_t size_;
    std::size_t offset_ = 0;
};

// A whole PTP/IP packet: header plus payload.
std::vector<std::uint8_t> packet(PacketType type, const std::vector<std::uint8_t>& payload);

}  // namespace skyprobe::emulator::ptp
