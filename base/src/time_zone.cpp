#include "skyprobe/base/time_zone.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace skyprobe {
namespace {

constexpr std::int64_t kSecondsPerDay = 86400;

std::int64_t to_unix_s(UtcTime t) {
    return std::chrono::floor<std::chrono::seconds>(t).time_since_epoch().count();
}

std::int64_t days_from_civil(int year, unsigned month, unsigned day) {
    using namespace std::chrono;
    return sys_days{std::chrono::year{year} / std::chrono::month{month} / std::chrono::day{day}}
        .time_since_epoch()
        .count();
}

constexpr std::int64_t kMinUtOffsetS = -89999;
constexpr std::int64_t kMaxUtOffsetS = 93599;

bool is_leap(int year) { return std::chrono::year{year}.is_leap(); }

int year_of(std::int64_t unix_s) {
    using namespace std::chrono;
    const auto days = sys_days{std::chrono::days{unix_s >= 0 ? unix_s / kSecondsPerDay
                                                             : (unix_s - kSecondsPerDay + 1) / kSecondsPerDay}};
    return static_cast<int>(year_month_day{days}.year());
}

std::int64_t read_be(const std::string& data, std::size_t pos, int bytes) {
    if (pos + static_cast<std::size_t>(bytes) > data.size()) throw std::invalid_argument("truncated");
    std::uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) v = (v << 8) | static_cast<unsigned char>(data[pos + static_cast<std::size_t>(i)]);
    if (bytes == 4) return static_cast<std::int32_t>(static_cast<std::uint32_t>(v));
    return static_cast<std::int64_t>(v);
}

// Zone names are relative paths of letters, digits and "/_-+"; nothing that could climb out.
bool valid_zone_name(const std::string& name) {
    if (name.empty() || name.size() > 64 || name.front() == '/' || name.find("..") != std::string::npos) return false;
    return std::all_of(name.begin(), name.end(), [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) || c == '/' || c == '_' || c == '-' || c == '+';
    });
}

class RuleParser {
public:
    explicit RuleParser(const std::string& text) : s_(text) {}

    TimeZone::Rule parse() {
        TimeZone::Rule rule;
        skip_name();
        rule.std_offset_s = -parse_hms(kMaxOffsetHours);
        if (at_end()) return rule;
        rule.has_dst = true;
        skip_name();
        rule.dst_offset_s = rule.std_offset_s + 3600;
        if (!at_end() && peek() != ',') rule.dst_offset_s = -parse_hms(kMaxOffsetHours);
        if (at_end()) throw error("DST without transition rules");
        expect(',');
        rule.start = parse_date();
        expect(',');
        rule.end = parse_date();
        if (!at_end()) throw error("trailing characters");
        return rule;
    }

private:
    const std::string& s_;
    std::size_t i_ = 0;

    bool at_end() const { return i_ >= s_.size(); }
    char peek() const { return s_[i_]; }
    std::invalid_argument error(const std::string& why) const {
        return std::invalid_argument("POSIX TZ rule '" + s_ + "': " + why);
    }
    void expect(char c) {
        if (at_end() || peek() != c) throw error(std::string("expected '") + c + "'");
        ++i_;
    }
    void skip_name() {
        if (!at_end() && peek() == '<') {
            const auto close = s_.find('>', i_);
            if (close == std::string::npos) throw error("unterminated <name>");
            i_ = close + 1;
            return;
        }
        const std::size_t begin = i_;
        while (!at_end() && std::isalpha(static_cast<unsigned char>(peek()))) ++i_;
        if (i_ - begin < 3) throw error("zone abbreviation too short");
    }
    int parse_int() {
        const std::size_t begin = i_;
        int v = 0;
        while (!at_end() && std::isdigit(static_cast<unsigned char>(peek())) && i_ - begin < 4) {
            v = v * 10 + (peek() - '0');
            ++i_;
        }
        if (i_ == begin) throw error("expected a number");
        return v;
    }
    // POSIX bounds an offset's hours by 24 and RFC 8536 a transition time's by 167; minutes and
    // seconds are below 60. Past these a "zone" would put a local day days away from UTC.
    static constexpr int kMaxOffsetHours = 24;
    static constexpr int kMaxTransitionHours = 167;
    std::int64_t parse_hms(int max_hours) {
        int sign = 1;
        if (!at_end() && (peek() == '+' || peek() == '-')) {
            sign = peek() == '-' ? -1 : 1;
            ++i_;
        }
        const int hours = parse_int();
        if (hours > max_hours) throw error("hours beyond " + std::to_string(max_hours));
        std::int64_t seconds = static_cast<std::int64_t>(hours) * 3600;
        for (int part = 0; part < 2 && !at_end() && peek() == ':'; ++part) {
            ++i_;
            const int value = parse_int();
            if (value > 59) throw error(part == 0 ? "minutes beyond 59" : "seconds beyond 59");
            seconds += static_cast<std::int64_t>(value) * (part == 0 ? 60 : 1);
        }
        return sign * seconds;
    }
    TimeZone::Rule::Date parse_date() {
        using Kind = TimeZone::Rule::Date::Kind;
        TimeZone::Rule::Date d;
        if (at_end()) throw error("missing date");
        if (peek() == 'M') {
            ++i_;
            d.kind = Kind::month_week_day;
            d.month = parse_int();
            expect('.');
            d.week = parse_int();
            expect('.');
            d.day = parse_int();
            if (d.month < 1 || d.month > 12 || d.week < 1 || d.week > 5 || d.day > 6) throw error("bad M date");
        } else if (peek() == 'J') {
            ++i_;
            d.kind = Kind::julian_no_leap;
            d.day = parse_int();
            if (d.day < 1 || d.day > 365) throw error("bad J date");
        } else {
            d.kind = Kind::zero_based;
            d.day = parse_int();
            if (d.day > 365) throw error("bad day number");
        }
        if (!at_end() && peek() == '/') {
            ++i_;
            d.time_s = parse_hms(kMaxTransitionHours);
        }
        return d;
    }
};

// Local (wall-clock, in the offset in effect before the transition) day number of a rule date.
std::int64_t rule_day(const TimeZone::Rule::Date& d, int year) {
    using Kind = TimeZone::Rule::Date::Kind;
    const std::int64_t jan1 = days_from_civil(year, 1, 1);
    switch (d.kind) {
        case Kind::julian_no_leap:
            return jan1 + d.day - 1 + ((is_leap(year) && d.day >= 60) ? 1 : 0);
        case Kind::zero_based:
            return jan1 + d.day;
        case Kind::month_week_day: {
            const std::int64_t first = days_from_civil(year, static_cast<unsigned>(d.month), 1);
            const std::int64_t first_weekday = ((first % 7) + 11) % 7;  // 1970-01-01 was a Thursday (4)
            std::int64_t day = first + (d.day - first_weekday + 7) % 7 + (d.week - 1) * 7;
            const unsigned next_month = d.month == 12 ? 1u : static_cast<unsigned>(d.month + 1);
            const std::int64_t month_end = days_from_civil(d.month == 12 ? year + 1 : year, next_month, 1);
            while (day >= month_end) day -= 7;
            return day;
        }
    }
    return jan1;
}

}  // namespace

std::int64_t TimeZone::Rule::offset_at(std::int64_t utc_s) const {
    if (!has_dst) return std_offset_s;
    const int year = year_of(utc_s + std_offset_s);
    const std::int64_t start_utc = rule_day(start, year) * kSecondsPerDay + start.time_s - std_offset_s;
    const std::int64_t end_utc = rule_day(end, year) * kSecondsPerDay + end.time_s - dst_offset_s;
    const bool dst = start_utc < end_utc ? (utc_s >= start_utc && utc_s < end_utc)
                                         : (utc_s < end_utc || utc_s >= start_utc);
    return dst ? dst_offset_s : std_offset_s;
}

TimeZone::Rule TimeZone::parse_posix_rule(const std::string& text) { return RuleParser(text).parse(); }

TimeZone TimeZone::utc() { return TimeZone{}; }

TimeZone TimeZone::load(const std::string& iana_name, const std::filesystem::path& zoneinfo_dir) {
    if (iana_name == "UTC" || iana_name == "Etc/UTC") return utc();
    if (!valid_zone_name(iana_name)) throw std::invalid_argument("time zone '" + iana_name + "' is not an IANA name");
    const auto path = zoneinfo_dir / iana_name;
    // A region's directory ("Europe") opens as a stream but cannot be read: no zone of that name.
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        throw std::invalid_argument("time zone '" + iana_name + "' is unknown (no file " + path.string() + ")");
    }
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::invalid_argument("time zone '" + iana_name + "' is unknown (no " + path.string() + ")");
    const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    try {
        if (data.size() < 44 || data.compare(0, 4, "TZif") != 0) throw std::invalid_argument("not a TZif file");
        const char version = data[4];
        // Counts are unsigned in RFC 8536 but a hostile file may set the top bit: each is
        // checked against a bound before any offset is computed from it.
        auto counts = [&](std::size_t at) {
            constexpr std::array<std::int64_t, 6> kMax{256, 256, 10000, 100000, 256, 65536};
            std::array<std::int64_t, 6> c{};
            for (std::size_t k = 0; k < 6; ++k) {
                c[k] = read_be(data, at + 20 + 4 * k, 4);
                if (c[k] < 0 || c[k] > kMax[k]) throw std::invalid_argument("bad counts");
            }
            return c;
        };
        // isutcnt, isstdcnt, leapcnt, timecnt, typecnt, charcnt
        auto c = counts(0);
        std::size_t pos = 44;
        int time_bytes = 4;
        if (version >= '2') {
            pos += static_cast<std::size_t>(c[3] * 5 + c[4] * 6 + c[5] + c[2] * 8 + c[1] + c[0]);
            c = counts(pos);
            pos += 44;
            time_bytes = 8;
        }
        const auto timecnt = static_cast<std::size_t>(c[3]);
        const auto typecnt = static_cast<std::size_t>(c[4]);
        if (typecnt == 0 || timecnt > 100000 || typecnt > 256) throw std::invalid_argument("bad counts");
        TimeZone zone;
        zone.name_ = iana_name;
        const std::size_t times_at = pos;
        const std::size_t idx_at = times_at + timecnt * static_cast<std::size_t>(time_bytes);
        const std::size_t types_at = idx_at + timecnt;
        std::vector<std::int64_t> type_offsets(typecnt);
        for (std::size_t k = 0; k < typecnt; ++k) {
            type_offsets[k] = read_be(data, types_at + 6 * k, 4);
            // RFC 8536 section 3.2: utoff lies in (-25 h, +26 h).
            if (type_offsets[k] < kMinUtOffsetS || type_offsets[k] > kMaxUtOffsetS) {
                throw std::invalid_argument("UT offset " + std::to_string(type_offsets[k]) + " s out of range");
            }
        }
        for (std::size_t k = 0; k < timecnt; ++k) {
            const auto type = static_cast<std::size_t>(static_cast<unsigned char>(data.at(idx_at + k)));
            if (type >= typecnt) throw std::invalid_argument("bad type index");
            const std::int64_t at_s = read_be(data, times_at + k * static_cast<std::size_t>(time_bytes), time_bytes);
            // Offsets are looked up by bisection: the times must ascend (RFC 8536 section 3.2).
            if (!zone.transitions_utc_s_.empty() && at_s <= zone.transitions_utc_s_.back()) {
                throw std::invalid_argument("transition times not ascending");
            }
            zone.transitions_utc_s_.push_back(at_s);
            zone.offsets_after_s_.push_back(type_offsets[type]);
        }
        zone.initial_offset_s_ = type_offsets[0];
        if (version >= '2') {
            const std::size_t footer_at = types_at + typecnt * 6 + static_cast<std::size_t>(c[5] + c[2] * 12 + c[1] + c[0]);
            if (footer_at < data.size() && data[footer_at] == '\n') {
                const auto end = data.find('\n', footer_at + 1);
                const std::string footer = data.substr(footer_at + 1, end == std::string::npos ? std::string::npos
                                                                                               : end - footer_at - 1);
                if (!footer.empty()) {
                    zone.rule_ = parse_posix_rule(footer);
                    zone.has_rule_ = true;
                }
            }
        }
        return zone;
    } catch (const std::exception& e) {
        throw std::invalid_argument("time zone '" + iana_name + "': " + path.string() + " is malformed (" + e.what() +
                                    ")");
    }
}

std::int64_t TimeZone::offset_at_s(std::int64_t utc_s) const {
    if (transitions_utc_s_.empty() || utc_s < transitions_utc_s_.front()) {
        return (transitions_utc_s_.empty() && has_rule_) ? rule_.offset_at(utc_s) : initial_offset_s_;
    }
    if (utc_s >= transitions_utc_s_.back() && has_rule_) return rule_.offset_at(utc_s);
    const auto it = std::upper_bound(transitions_utc_s_.begin(), transitions_utc_s_.end(), utc_s);
    return offsets_after_s_[static_cast<std::size_t>(it - transitions_utc_s_.begin()) - 1];
}

std::chrono::seconds TimeZone::offset_at(UtcTime t) const { return std::chrono::seconds{offset_at_s(to_unix_s(t))}; }

std::chrono::year_month_day TimeZone::local_date(UtcTime t) const {
    const auto local = std::chrono::floor<std::chrono::seconds>(t) + offset_at(t);
    return std::chrono::year_month_day{std::chrono::floor<std::chrono::days>(local)};
}

std::pair<UtcTime, UtcTime> TimeZone::local_day_utc(std::chrono::year_month_day day) const {
    // local(u) = u + offset(u) is piecewise linear with slope 1 between transitions; the day
    // begins at the first instant whose local time reaches midnight (handles gaps and overlaps).
    auto first_reaching = [this](std::int64_t local_s) {
        const std::int64_t lo = local_s - 30 * 3600;
        const std::int64_t hi = local_s + 30 * 3600;
        std::vector<std::int64_t> cuts{lo};
        for (std::int64_t s = lo; s < hi; s += 900) {  // offsets change on whole quarter hours
            if (offset_at_s(s) != offset_at_s(s + 900)) {
                std::int64_t a = s, b = s + 900;  // transition in (a, b]
                while (b - a > 1) {
                    const std::int64_t m = a + (b - a) / 2;
                    (offset_at_s(m) == offset_at_s(a) ? a : b) = m;
                }
                cuts.push_back(b);
            }
        }
        cuts.push_back(hi);
        std::int64_t best = hi;
        for (std::size_t k = 0; k + 1 < cuts.size(); ++k) {
            const std::int64_t candidate = std::max(cuts[k], local_s - offset_at_s(cuts[k]));
            if (candidate < cuts[k + 1]) best = std::min(best, candidate);
        }
        return best;
    };
    const std::int64_t local_midnight = std::chrono::sys_days{day}.time_since_epoch().count() * kSecondsPerDay;
    const auto begin = first_reaching(local_midnight);
    const auto end = first_reaching(local_midnight + kSecondsPerDay);
    return {UtcTime{std::chrono::seconds{begin}}, UtcTime{std::chrono::seconds{end}}};
}

std::chrono::year_month_day parse_date(const std::string& text) {
    auto bad = [&]() { return std::invalid_argument("date '" + text.substr(0, 40) + "' is not YYYY-MM-DD"); };
    if (text.size() != 10 || text[4] != '-' || text[7] != '-') throw bad();
    for (std::size_t k : {0u, 1u, 2u, 3u, 5u, 6u, 8u, 9u}) {
        if (!std::isdigit(static_cast<unsigned char>(text[k]))) throw bad();
    }
    const int y = std::stoi(text.substr(0, 4));
    const unsigned m = static_cast<unsigned>(std::stoi(text.substr(5, 2)));
    const unsigned d = static_cast<unsigned>(std::stoi(text.substr(8, 2)));
    const std::chrono::year_month_day ymd{std::chrono::year{y}, std::chrono::month{m}, std::chrono::day{d}};
    if (!ymd.ok()) throw std::invalid_argument("date '" + text + "' does not exist in the calendar");
    return ymd;
}

std::string format_date(std::chrono::year_month_day day) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%04d-%02u-%02u", static_cast<int>(day.year()), static_cast<unsigned>(day.month()),
                  static_cast<unsigned>(day.day()));
    return buf;
}

}  // namespace skyprobe
