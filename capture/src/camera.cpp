#include "skyprobe/capture/camera.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string_view>

namespace skyprobe {

namespace {

struct NominalShutter {
    double seconds;
    const char* label;
};

// The 1/3-stop shutter scale as cameras print it. The values are the printed nominal ones
// (1/8000 is 0.000125 s, 1/30 is not 1/32) so exposure arithmetic matches what a camera reports.
constexpr NominalShutter kNominalShutters[] = {
    {1.0 / 8000, "1/8000"},
    {1.0 / 6400, "1/6400"},
    {1.0 / 5000, "1/5000"},
    {1.0 / 4000, "1/4000"},
    {1.0 / 3200, "1/3200"},
    {1.0 / 2500, "1/2500"},
    {1.0 / 2000, "1/2000"},
    {1.0 / 1600, "1/1600"},
    {1.0 / 1250, "1/1250"},
    {1.0 / 1000, "1/1000"},
    {1.0 / 800, "1/800"},
    {1.0 / 640, "1/640"},
    {1.0 / 500, "1/500"},
    {1.0 / 400, "1/400"},
    {1.0 / 320, "1/320"},
    {1.0 / 250, "1/250"},
    {1.0 / 200, "1/200"},
    {1.0 / 160, "1/160"},
    {1.0 / 125, "1/125"},
    {1.0 / 100, "1/100"},
    {1.0 / 80, "1/80"},
    {1.0 / 60, "1/60"},
    {1.0 / 50, "1/50"},
    {1.0 / 40, "1/40"},
    {1.0 / 30, "1/30"},
    {1.0 / 25, "1/25"},
    {1.0 / 20, "1/20"},
    {1.0 / 15, "1/15"},
    {1.0 / 13, "1/13"},
    {1.0 / 10, "1/10"},
    {1.0 / 8, "1/8"},
    {1.0 / 6, "1/6"},
    {1.0 / 5, "1/5"},
    {1.0 / 4, "1/4"},
    {0.3, "0.3"},
    {0.4, "0.4"},
    {0.5, "0.5"},
    {0.6, "0.6"},
    {0.8, "0.8"},
    {1.0, "1"},
    {1.3, "1.3"},
    {1.6, "1.6"},
    {2.0, "2"},
    {2.5, "2.5"},
    {3.2, "3.2"},
    {4.0, "4"},
    {5.0, "5"},
    {6.0, "6"},
    {8.0, "8"},
    {10.0, "10"},
    {13.0, "13"},
    {15.0, "15"},
    {20.0, "20"},
    {25.0, "25"},
    {30.0, "30"},
};

// The 1/3-stop aperture scale as lenses mark it.
constexpr double kNominalFNumbers[] = {1.0, 1.1, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.5, 2.8, 3.2, 3.5, 4.0,
                                       4.5, 5.0, 5.6, 6.3, 7.1, 8.0, 9.0, 10,  11,  13,  14,  16,  18,
                                       20,  22,  25,  29,  32,  36,  40,  45,  51,  57,  64};

// Two nominal values closer than this (relative) are the same setting: it absorbs the rounding
// of a value that went through text, EXIF rationals or float.
constexpr double kSameSettingRelative = 1e-6;

bool same_setting(double a, double b) { return std::abs(a - b) <= kSameSettingRelative * std::max(a, b); }

Snapped snap_log(const std::vector<double>& values, double requested, const char* what) {
    if (!(requested > 0.0) || !std::isfinite(requested)) {
        throw std::invalid_argument(std::string("cannot snap ") + what + " " + std::to_string(requested) +
                                    ": it must be a positive finite number");
    }
    if (values.empty()) {
        throw std::invalid_argument(std::string("cannot snap ") + what + ": the camera lists no values");
    }
    double best = values.front();
    double best_distance = std::numeric_limits<double>::infinity();
    for (const double v : values) {
        const double distance = std::abs(std::log2(v / requested));
        if (distance < best_distance) {
            best = v;
            best_distance = distance;
        }
    }
    return {best, std::log2(best / requested)};
}

std::string trim_decimal(double value) {
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%.6g", value);
    return buffer;
}

double parse_positive_number(const std::string& whole, std::string_view part) {
    double value = 0.0;
    const char* begin = part.data();
    const char* end = part.data() + part.size();
    const auto result = std::from_chars(begin, end, value);
    if (part.empty() || result.ec != std::errc{} || result.ptr != end || !std::isfinite(value) || value <= 0.0) {
        throw std::invalid_argument("invalid shutter speed '" + whole +
                                    "': expected a fraction like 1/8000 or decimal seconds like 0.3 or 30");
    }
    return value;
}

}  // namespace

double RawFrame::mean_dn_above_black() const {
    if (cfa_dn.empty()) return 0.0;
    double sum = 0.0;
    for (const auto v : cfa_dn) sum += std::max(0, static_cast<int>(v) - black_level_dn);
    return sum / static_cast<double>(cfa_dn.size());
}

std::string CfaPattern::name() const {
    std::string out;
    for (const CfaColor c : at) {
        out += c == CfaColor::red ? 'R' : c == CfaColor::green ? 'G' : 'B';
    }
    return out;
}

CfaPattern CfaPattern::from_name(const std::string& name) {
    const auto fail = [&] {
        throw std::invalid_argument("invalid CFA pattern '" + name +
                                    "': expected a 2x2 Bayer tile, one of RGGB, BGGR, GRBG, GBRG");
    };
    if (name.size() != 4) {
        fail();
    }
    CfaPattern p;
    int counts[3] = {0, 0, 0};
    for (std::size_t i = 0; i < 4; ++i) {
        const char c = static_cast<char>(std::toupper(static_cast<unsigned char>(name[i])));
        if (c == 'R') {
            p.at[i] = CfaColor::red;
        } else if (c == 'G') {
            p.at[i] = CfaColor::green;
        } else if (c == 'B') {
            p.at[i] = CfaColor::blue;
        } else {
            fail();
        }
        ++counts[static_cast<int>(p.at[i])];
    }
    // A Bayer tile has its greens on a diagonal.
    if (counts[0] != 1 || counts[1] != 2 || counts[2] != 1 || !(p.at[0] == p.at[3] || p.at[1] == p.at[2])) {
        fail();
    }
    return p;
}

const char* to_string(CameraError::Kind kind) {
    switch (kind) {
        case CameraError::Kind::busy:
            return "busy";
        case CameraError::Kind::timeout:
            return "timeout";
        case CameraError::Kind::disconnected:
            return "disconnected";
        case CameraError::Kind::setting_rejected:
            return "setting_rejected";
        case CameraError::Kind::unsupported:
            return "unsupported";
        case CameraError::Kind::protocol:
            return "protocol";
        case CameraError::Kind::decode:
            return "decode";
    }
    return "unknown";
}

Snapped snap_shutter(const CameraCapabilities& caps, double shutter_s) {
    return snap_log(caps.shutter_speeds_s, shutter_s, "shutter speed");
}

Snapped snap_f_number(const CameraCapabilities& caps, double f_number) {
    return snap_log(caps.f_numbers, f_number, "f-number");
}

std::string format_shutter(double shutter_s) {
    if (!(shutter_s > 0.0) || !std::isfinite(shutter_s)) {
        throw std::invalid_argument("cannot format shutter speed " + std::to_string(shutter_s) +
                                    ": it must be a positive finite number");
    }
    for (const auto& nominal : kNominalShutters) {
        if (same_setting(nominal.seconds, shutter_s)) {
            return nominal.label;
        }
    }
    // Off-scale values: cameras print fractions below ~0.3 s and decimals above.
    if (shutter_s < 0.28) {
        const double denominator = 1.0 / shutter_s;
        const double rounded = std::round(denominator);
        if (rounded >= 1.0 && std::abs(denominator - rounded) <= 1e-6 * denominator) {
            return "1/" + trim_decimal(rounded);
        }
    }
    return trim_decimal(shutter_s);
}

double parse_shutter(const std::string& text) {
    std::string_view body = text;
    if (!body.empty() && (body.back() == 's' || body.back() == 'S')) {
        body.remove_suffix(1);
    }
    const auto slash = body.find('/');
    if (slash == std::string_view::npos) {
        return parse_positive_number(text, body);
    }
    const double numerator = parse_positive_number(text, body.substr(0, slash));
    const double denominator = parse_positive_number(text, body.substr(slash + 1));
    return numerator / denominator;
}

std::vector<double> standard_shutter_speeds_s(double shortest_s, double longest_s) {
    if (!(shortest_s > 0.0) || !(longest_s >= shortest_s) || !std::isfinite(longest_s)) {
        throw std::invalid_argument("invalid shutter range " + std::to_string(shortest_s) + " s to " +
                                    std::to_string(longest_s) + " s: need 0 < shortest <= longest");
    }
    std::vector<double> out;
    for (const auto& nominal : kNominalShutters) {
        const bool above = nominal.seconds >= shortest_s || same_setting(nominal.seconds, shortest_s);
        const bool below = nominal.seconds <= longest_s || same_setting(nominal.seconds, longest_s);
        if (above && below) {
            out.push_back(nominal.seconds);
        }
    }
    if (out.empty()) {
        throw std::invalid_argument("no standard shutter speed between " + format_shutter(shortest_s) + " and " +
                                    format_shutter(longest_s) + " (the scale runs 1/8000 to 30 s)");
    }
    return out;
}

std::vector<double> standard_f_numbers(double widest, double narrowest) {
    if (!(widest > 0.0) || !(narrowest >= widest) || !std::isfinite(narrowest)) {
        throw std::invalid_argument("invalid aperture range f/" + std::to_string(widest) + " to f/" +
                                    std::to_string(narrowest) + ": need 0 < widest <= narrowest");
    }
    std::vector<double> out;
    for (const double n : kNominalFNumbers) {
        const bool above = n >= widest || same_setting(n, widest);
        const bool below = n <= narrowest || same_setting(n, narrowest);
        if (above && below) {
            out.push_back(n);
        }
    }
    if (out.empty()) {
        throw std::invalid_argument("no standard f-number between f/" + trim_decimal(widest) + " and f/" +
                                    trim_decimal(narrowest) + " (the scale runs f/1 to f/64)");
    }
    return out;
}

}  // namespace skyprobe
