#include "skyprobe/bench/float_dng.hpp"

#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>

namespace skyprobe::bench {
namespace {

enum Tag : std::uint16_t {
    kWidth = 256, kHeight = 257, kBitsPerSample = 258, kCompression = 259, kPredictor = 317,
    kTileWidth = 322, kTileLength = 323, kTileOffsets = 324, kTileBytes = 325, kSubIfds = 330,
    kSampleFormat = 339, kCfaPattern = 33422, kBlackLevel = 50714, kWhiteLevel = 50717,
};
constexpr std::uint16_t kDeflate = 8;
constexpr std::uint16_t kFloatingPointX2Predictor = 34894;  // DNG 1.4, what HDRMerge writes
constexpr std::uint16_t kFloatSampleFormat = 3;

struct Entry {
    std::uint16_t type = 0;
    std::uint32_t count = 0;
    std::uint32_t value_or_offset = 0;
    std::size_t position = 0;  // where the 4-byte value field sits in the file
};

class TiffFile {
public:
    explicit TiffFile(const std::filesystem::path& path) : path_(path.string()) {
        std::ifstream in(path, std::ios::binary);
        if (!in) fail("cannot open");
        bytes_.assign(std::istreambuf_iterator<char>(in), {});
        if (bytes_.size() < 8) fail("too short for TIFF");
        if (bytes_[0] == 'I' && bytes_[1] == 'I') {
            little_ = true;
        } else if (bytes_[0] == 'M' && bytes_[1] == 'M') {
            little_ = false;
        } else {
            fail("not a TIFF/DNG file");
        }
    }
    [[noreturn]] void fail(const std::string& what) const { throw std::runtime_error(path_ + ": " + what); }

    std::uint32_t u16(std::size_t at) const {
        check(at, 2);
        return little_ ? bytes_[at] | (bytes_[at + 1] << 8) : (bytes_[at] << 8) | bytes_[at + 1];
    }
    std::uint32_t u32(std::size_t at) const {
        check(at, 4);
        return little_ ? u16(at) | (u16(at + 2) << 16) : (u16(at) << 16) | u16(at + 2);
    }
    std::map<std::uint16_t, Entry> ifd(std::size_t at) const {
        std::map<std::uint16_t, Entry> out;
        const std::uint32_t n = u16(at);
        for (std::uint32_t i = 0; i < n; ++i) {
            const std::size_t e = at + 2 + 12 * i;
            out[static_cast<std::uint16_t>(u16(e))] = {static_cast<std::uint16_t>(u16(e + 2)), u32(e + 4), u32(e + 8),
                                                       e + 8};
        }
        return out;
    }
    // Value i of an entry of SHORT/LONG/BYTE/RATIONAL type.
    double value(const Entry& e, std::uint32_t i = 0) const {
        const std::size_t size = e.type == 3 ? 2 : (e.type == 1 || e.type == 7) ? 1 : e.type == 5 ? 8 : 4;
        const std::size_t base = size * e.count <= 4 ? e.position : e.value_or_offset;
        const std::size_t at = base + size * i;
        switch (e.type) {
            case 1: case 7: check(at, 1); return bytes_[at];
            case 3: return u16(at);
            case 4: return u32(at);
            case 5: return static_cast<double>(u32(at)) / static_cast<double>(u32(at + 4));
            default: fail("unsupported TIFF field type " + std::to_string(e.type));
        }
    }
    double field(const std::map<std::uint16_t, Entry>& ifd, std::uint16_t tag, std::uint32_t i = 0) const {
        auto it = ifd.find(tag);
        if (it == ifd.end()) fail("missing TIFF tag " + std::to_string(tag));
        if (i >= it->second.count) fail("TIFF tag " + std::to_string(tag) + " has too few values");
        return value(it->second, i);
    }
    const std::vector<unsigned char>& bytes() const { return bytes_; }
    void check(std::size_t at, std::size_t n) const {
        if (at + n > bytes_.size()) fail("truncated (offset " + std::to_string(at) + ")");
    }

private:
    std::string path_;
    std::vector<unsigned char> bytes_;
    bool little_ = true;
};

float half_to_float(std::uint32_t h) {
    const std::uint32_t sign = (h & 0x8000u) << 16, exponent = (h >> 10) & 0x1f, mantissa = h & 0x3ff;
    if (exponent == 0) return (sign ? -1.f : 1.f) * std::ldexp(static_cast<float>(mantissa), -24);
    if (exponent == 31) return std::bit_cast<float>(sign | 0x7f800000u | (mantissa << 13));
    return std::bit_cast<float>(sign | ((exponent + 112) << 23) | (mantissa << 13));
}

float fp24_to_float(std::uint32_t b0, std::uint32_t b1, std::uint32_t b2) {
    const std::uint32_t sign = (b0 & 0x80u) << 24, exponent = b0 & 0x7f, mantissa = (b1 << 8) | b2;
    if (exponent == 0 && mantissa == 0) return sign ? -0.f : 0.f;
    if (exponent == 0x7f) return std::bit_cast<float>(sign | 0x7f800000u | (mantissa << 7));
    return std::bit_cast<float>(sign | ((exponent - 64 + 127) << 23) | (mantissa << 7));
}

// Undoes the floating-point predictor on one tile row: byte differences two apart, then byte
// planes (most significant first) back into samples.
void decode_row(unsigned char* row, int tile_width, int bytes_per_sample, float* out, int columns) {
    const std::size_t n = static_cast<std::size_t>(tile_width) * bytes_per_sample;
    for (std::size_t i = 2; i < n; ++i) row[i] = static_cast<unsigned char>(row[i] + row[i - 2]);
    for (int c = 0; c < columns; ++c) {
        const auto plane = [&](int p) { return static_cast<std::uint32_t>(row[c + static_cast<std::size_t>(tile_width) * p]); };
        if (bytes_per_sample == 4) {
            out[c] = std::bit_cast<float>((plane(0) << 24) | (plane(1) << 16) | (plane(2) << 8) | plane(3));
        } else if (bytes_per_sample == 3) {
            out[c] = fp24_to_float(plane(0), plane(1), plane(2));
        } else {
            out[c] = half_to_float((plane(0) << 8) | plane(1));
        }
    }
}

}  // namespace

FloatMosaic read_float_dng(const std::filesystem::path& path) {
    const TiffFile tiff(path);
    auto ifd = tiff.ifd(tiff.u32(4));
    if (ifd.count(kSubIfds)) ifd = tiff.ifd(static_cast<std::size_t>(tiff.field(ifd, kSubIfds)));
    if (tiff.field(ifd, kCompression) != kDeflate || tiff.field(ifd, kPredictor) != kFloatingPointX2Predictor ||
        tiff.field(ifd, kSampleFormat) != kFloatSampleFormat) {
        tiff.fail("only Deflate + floating-point predictor 34894 float CFA data is supported");
    }
    FloatMosaic m;
    m.width_px = static_cast<int>(tiff.field(ifd, kWidth));
    m.height_px = static_cast<int>(tiff.field(ifd, kHeight));
    const int bps = static_cast<int>(tiff.field(ifd, kBitsPerSample)) / 8;
    if (bps < 2 || bps > 4) tiff.fail("unsupported float width " + std::to_string(8 * bps) + " bits");
    const int tw = static_cast<int>(tiff.field(ifd, kTileWidth)), tl = static_cast<int>(tiff.field(ifd, kTileLength));
    if (m.width_px <= 0 || m.height_px <= 0 || tw <= 0 || tl <= 0) tiff.fail("bad image or tile size");
    for (int i = 0; i < 4; ++i) {
        const int c = static_cast<int>(tiff.field(ifd, kCfaPattern, static_cast<std::uint32_t>(i)));
        if (c < 0 || c > 2) tiff.fail("CFA colour " + std::to_string(c) + " is not R, G or B");
        m.cfa.at[static_cast<std::size_t>(i)] = static_cast<CfaColor>(c);
    }
    m.black_level = ifd.count(kBlackLevel) ? tiff.field(ifd, kBlackLevel) : 0.0;
    m.white_level = ifd.count(kWhiteLevel) ? tiff.field(ifd, kWhiteLevel) : 1.0;
    m.value.assign(static_cast<std::size_t>(m.width_px) * static_cast<std::size_t>(m.height_px), 0.f);
    const int across = (m.width_px + tw - 1) / tw, down = (m.height_px + tl - 1) / tl;
    std::vector<unsigned char> tile(static_cast<std::size_t>(tw) * tl * bps);
    for (int ty = 0; ty < down; ++ty) {
        for (int tx = 0; tx < across; ++tx) {
            const auto t = static_cast<std::uint32_t>(ty * across + tx);
            const std::size_t offset = static_cast<std::size_t>(tiff.field(ifd, kTileOffsets, t));
            const std::size_t size = static_cast<std::size_t>(tiff.field(ifd, kTileBytes, t));
            tiff.check(offset, size);
            uLongf out_len = static_cast<uLongf>(tile.size());
            if (uncompress(tile.data(), &out_len, tiff.bytes().data() + offset, static_cast<uLong>(size)) != Z_OK ||
                out_len != tile.size()) {
                tiff.fail("tile " + std::to_string(t) + " does not inflate to its size");
            }
            const int columns = std::min(tw, m.width_px - tx * tw);
            for (int r = 0; r < tl && ty * tl + r < m.height_px; ++r) {
                float* dst = &m.value[static_cast<std::size_t>(ty * tl + r) * static_cast<std::size_t>(m.width_px) +
                                      static_cast<std::size_t>(tx * tw)];
                decode_row(tile.data() + static_cast<std::size_t>(r) * tw * bps, tw, bps, dst, columns);
            }
        }
    }
    return m;
}

}  // namespace skyprobe::bench
