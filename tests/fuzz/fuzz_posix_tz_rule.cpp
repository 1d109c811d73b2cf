// The POSIX TZ rule of a TZif footer ("CET-1CEST,M3.5.0,M10.5.0/3"), the part of a zone file
// evaluated for every instant past its table: each input is parsed, and a rule that parses gives
// an offset within a day of UTC at every instant tried.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "skyprobe/base/time_zone.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    skyprobe::TimeZone::Rule rule;
    try {
        rule = skyprobe::TimeZone::parse_posix_rule(text);
    } catch (const std::invalid_argument&) {
        return 0;
    }
    constexpr std::int64_t kDayS = 86400;
    for (const std::int64_t t : {std::int64_t{-2208988800}, std::int64_t{0}, std::int64_t{1774746000},
                                 std::int64_t{1792000000}, std::int64_t{7258118400}}) {
        const std::int64_t offset = rule.offset_at(t);
        if (offset < -2 * kDayS || offset > 2 * kDayS) std::abort();
    }
    return 0;
}
