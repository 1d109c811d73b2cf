// The Range header of a download (RFC 7233) against a file of any size: the input's first 8 bytes
// are the file's size, the rest the header's value. A partial answer's ranges lie in the file, are
// at most kMaxByteRanges, and their multipart body's pieces add up to the Content-Length announced
// and stay inside the file.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>

#include "skyprobe/daemon/http_ranges.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace skyprobe::daemon;
    std::uint64_t file_bytes = 0;
    if (size >= sizeof file_bytes) {
        std::memcpy(&file_bytes, data, sizeof file_bytes);
        data += sizeof file_bytes;
        size -= sizeof file_bytes;
    }
    const std::string_view header(reinterpret_cast<const char*>(data), size);
    const RangeRequest request = parse_byte_ranges(header, file_bytes);
    if (request.verdict != RangeVerdict::partial) {
        if (!request.ranges.empty()) std::abort();
        return 0;
    }
    if (request.ranges.empty() || request.ranges.size() > kMaxByteRanges) std::abort();
    for (const ByteRange& r : request.ranges) {
        if (r.first > r.last || r.last >= file_bytes) std::abort();
    }
    if (request.ranges.size() < 2) return 0;
    const auto pieces = multipart_byteranges(request.ranges, file_bytes, "image/x-exr", "fuzz_boundary");
    std::uint64_t sum = 0;
    for (const BodyPiece& p : pieces) {
        if (p.file_length != 0 && (p.file_offset >= file_bytes || p.file_length > file_bytes - p.file_offset)) {
            std::abort();
        }
        sum += p.length();
    }
    if (sum != total_length(pieces)) std::abort();
    return 0;
}
