#include "skyprobe/daemon/http_ranges.hpp"

#include <charconv>

namespace skyprobe::daemon {

namespace {

std::string_view trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
    return s;
}

bool parse_number(std::string_view s, std::uint64_t& out) {
    if (s.empty() || s.size() > 19) return false;
    for (const char c : s)
        if (c < '0' || c > '9') return false;
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
    return ec == std::errc{} && ptr == s.data() + s.size();
}

}  // namespace

RangeRequest parse_byte_ranges(std::string_view header, std::uint64_t size) {
    RangeRequest out;
    header = trim(header);
    if (header.empty()) return out;
    constexpr std::string_view kUnit = "bytes=";
    if (header.substr(0, kUnit.size()) != kUnit) return {RangeVerdict::malformed, {}};
    header.remove_prefix(kUnit.size());
    std::size_t specs = 0;
    while (true) {
        const auto comma = header.find(',');
        const std::string_view spec = trim(header.substr(0, comma));
        if (++specs > kMaxByteRanges) return {RangeVerdict::too_many, {}};
        const auto dash = spec.find('-');
        if (dash == std::string_view::npos) return {RangeVerdict::malformed, {}};
        const std::string_view a = spec.substr(0, dash);
        const std::string_view b = spec.substr(dash + 1);
        std::uint64_t first = 0;
        std::uint64_t last = 0;
        if (a.empty()) {  // suffix: the last b bytes
            if (!parse_number(b, last)) return {RangeVerdict::malformed, {}};
            if (last > 0 && size > 0) out.ranges.push_back({size - std::min(last, size), size - 1});
        } else {
            if (!parse_number(a, first)) return {RangeVerdict::malformed, {}};
            if (b.empty()) {
                last = UINT64_MAX;
            } else if (!parse_number(b, last) || last < first) {
                return {RangeVerdict::malformed, {}};
            }
            if (first < size) out.ranges.push_back({first, std::min(last, size - 1)});  // end clamped to EOF
        }
        if (comma == std::string_view::npos) break;
        header.remove_prefix(comma + 1);
    }
    out.verdict = out.ranges.empty() ? RangeVerdict::unsatisfiable : RangeVerdict::partial;
    return out;
}

std::vector<BodyPiece> multipart_byteranges(const std::vector<ByteRange>& ranges, std::uint64_t size,
                                            const std::string& content_type, const std::string& boundary) {
    std::vector<BodyPiece> pieces;
    for (std::size_t i = 0; i < ranges.size(); ++i) {
        const ByteRange& r = ranges[i];
        pieces.push_back({std::string(i ? "\r\n" : "") + "--" + boundary + "\r\nContent-Type: " + content_type +
                              "\r\nContent-Range: bytes " + std::to_string(r.first) + "-" + std::to_string(r.last) +
                              "/" + std::to_string(size) + "\r\n\r\n",
                          0, 0});
        pieces.push_back({"", r.first, r.length()});
    }
    pieces.push_back({"\r\n--" + boundary + "--\r\n", 0, 0});
    return pieces;
}

std::uint64_t total_length(const std::vector<BodyPiece>& pieces) {
    std::uint64_t n = 0;
    for (const auto& p : pieces) n += p.length();
    return n;
}

}  // namespace skyprobe::daemon
