#include "skyprobe/capture/ptpip_wire.hpp"

#include <limits>

namespace skyprobe::emulator::ptp {

Writer& Writer::u8(std::uint8_t v) {
    data_.push_back(v);
    return *this;
}

Writer& Writer::u16(std::uint16_t v) {
    data_.push_back(static_cast<std::uint8_t>(v & 0xFF));
    data_.push_back(static_cast<std::uint8_t>(v >> 8));
    return *this;
}

Writer& Writer::u32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) data_.push_back(static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF));
    return *this;
}

Writer& Writer::u64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) data_.push_back(static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF));
    return *this;
}

Writer& Writer::string(const std::string& ascii) {
    if (ascii.empty()) return u8(0);
    if (ascii.size() > 254) throw WireError("PTP string longer than 254 characters: '" + ascii + "'");
    u8(static_cast<std::uint8_t>(ascii.size() + 1));
    for (const char c : ascii) u16(static_cast<std::uint8_t>(c));
    return u16(0);
}

Writer& Writer::array16(const std::vector<std::uint16_t>& values) {
    u32(static_cast<std::uint32_t>(values.size()));
    for (const auto v : values) u16(v);
    return *this;
}

Writer& Writer::array32(const std::vector<std::uint32_t>& values) {
    u32(static_cast<std::uint32_t>(values.size()));
    for (const auto v : values) u32(v);
    return *this;
}

Writer& Writer::bytes(const std::vector<std::uint8_t>& data) {
    data_.insert(data_.end(), data.begin(), data.end());
    return *this;
}

Writer& Writer::ucs2z(const std::string& ascii) {
    for (const char c : ascii) u16(static_cast<std::uint8_t>(c));
    return u16(0);
}

void Reader::need(std::size_t n, const char* what) const {
    if (size_ - offset_ < n) {
        throw WireError(std::string("PTP/IP packet too short for ") + what + ": " + std::to_string(size_ - offset_) +
                        " bytes left, " + std::to_string(n) + " needed");
    }
}

std::uint16_t Reader::u16(const char* what) {
    need(2, what);
    const auto v = static_cast<std::uint16_t>(data_[offset_] | (data_[offset_ + 1] << 8));
    offset_ += 2;
    return v;
}

std::uint32_t Reader::u32(const char* what) {
    need(4, what);
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(data_[offset_ + static_cast<std::size_t>(i)]) << (8 * i);
    offset_ += 4;
    return v;
}

std::uint64_t Reader::u64(const char* what) {
    need(8, what);
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(data_[offset_ + static_cast<std::size_t>(i)]) << (8 * i);
    offset_ += 8;
    return v;
}

void Reader::skip(std::size_t n, const char* what) {
    need(n, what);
    offset_ += n;
}

std::vector<std::uint8_t> packet(PacketType type, const std::vector<std::uint8_t>& payload) {
    if (payload.size() > std::numeric_limits<std::uint32_t>::max() - kHeaderBytes) {
        throw WireError("PTP/IP payload of " + std::to_string(payload.size()) + " bytes does not fit one packet");
    }
    Writer w;
    w.u32(static_cast<std::uint32_t>(payload.size() + kHeaderBytes)).u32(type).bytes(payload);
    return w.take();
}

}  // namespace skyprobe::emulator::ptp
