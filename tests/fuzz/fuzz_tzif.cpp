// The TZif reader (RFC 8536) on any bytes found where a zone file should be: each input is written
// as a zone file in a private zoneinfo directory and loaded; a file that loads answers offsets and
// local days for instants across the table and the footer rule, a malformed one is refused with
// std::invalid_argument naming the zone.
#include <unistd.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/base/time_zone.hpp"

namespace {

// A zoneinfo directory of this process's own (the fuzzer runs each input in one process).
const std::filesystem::path& zoneinfo_dir() {
    static const std::filesystem::path dir = [] {
        auto d = std::filesystem::temp_directory_path() / ("skyprobe-fuzz-tzif-" + std::to_string(::getpid()));
        std::filesystem::create_directories(d / "Fuzz");
        return d;
    }();
    return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    {
        std::ofstream out(zoneinfo_dir() / "Fuzz" / "Zone", std::ios::binary | std::ios::trunc);
        out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    }
    skyprobe::TimeZone zone = skyprobe::TimeZone::utc();
    try {
        zone = skyprobe::TimeZone::load("Fuzz/Zone", zoneinfo_dir());
    } catch (const std::invalid_argument&) {
        return 0;
    }
    using namespace std::chrono;
    for (const char* when : {"1900-01-01T00:00:00Z", "1970-01-01T00:00:00Z", "2026-03-29T01:30:00Z",
                             "2026-10-25T00:59:59Z", "2200-07-01T12:00:00Z"}) {
        const skyprobe::UtcTime t = skyprobe::parse_iso8601(when);
        const seconds offset = zone.offset_at(t);
        // Real zones lie within a day of UTC; the reader must refuse anything that would not.
        if (offset < -hours(26) || offset > hours(26)) std::abort();
        const year_month_day day = zone.local_date(t);
        const auto [begin, end] = zone.local_day_utc(day);
        if (!(begin < end)) std::abort();
    }
    return 0;
}
