// Byte ranges of a download (RFC 7233), applied by the file handlers themselves: httplib 0.11.4
// applies Range to every answer (JSON included), takes any number of ranges, does not clamp an
// end past the file and frames multipart answers wrongly. Here a Range is parsed against the
// file's size, at most kMaxByteRanges ranges, ends clamped, and a multipart/byteranges body laid
// out exactly, its length known before the first byte is sent.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace skyprobe::daemon {

inline constexpr std::size_t kMaxByteRanges = 16;

struct ByteRange {
    std::uint64_t first = 0;
    std::uint64_t last = 0;  // inclusive, < the file's size
    std::uint64_t length() const { return last - first + 1; }
};

enum class RangeVerdict {
    whole,          // no Range header: the whole file (200)
    partial,        // the ranges (206)
    unsatisfiable,  // none lies in the file (416)
    malformed,      // not a bytes-range set (416)
    too_many,       // more than kMaxByteRanges ranges (416)
};

struct RangeRequest {
    RangeVerdict verdict = RangeVerdict::whole;
    std::vector<ByteRange> ranges;  // for `partial`, in the client's order
};

// `header` is the Range header's value ("" when absent); `size` the file's byte count.
RangeRequest parse_byte_ranges(std::string_view header, std::uint64_t size);

// One piece of an answer body: literal bytes, or a span of the file.
struct BodyPiece {
    std::string literal;
    std::uint64_t file_offset = 0;
    std::uint64_t file_length = 0;  // 0: the piece is `literal`
    std::uint64_t length() const { return file_length ? file_length : literal.size(); }
};

// The multipart/byteranges body for several ranges, as pieces whose lengths add up to the
// Content-Length; `boundary` must not occur in the file's parts' headers (it is ours).
std::vector<BodyPiece> multipart_byteranges(const std::vector<ByteRange>& ranges, std::uint64_t size,
                                            const std::string& content_type, const std::string& boundary);
std::uint64_t total_length(const std::vector<BodyPiece>& pieces);

}  // namespace skyprobe::daemon
