#include "skyprobe/capture/probe_flag.hpp"

#include <algorithm>

namespace skyprobe {

const char* to_string(ProbeFlag flag) {
    switch (flag) {
        case ProbeFlag::sun_clipped:
            return "sun_clipped";
        case ProbeFlag::shadows_underexposed:
            return "shadows_underexposed";
        case ProbeFlag::sky_saturated:
            return "sky_saturated";
        case ProbeFlag::frame_limit_reached:
            return "frame_limit_reached";
        case ProbeFlag::fell_back_to_paper:
            return "fell_back_to_paper";
        case ProbeFlag::plan_extended:
            return "plan_extended";
        case ProbeFlag::long_exposure:
            return "long_exposure";
        case ProbeFlag::numeric_fallback:
            return "numeric_fallback";
        case ProbeFlag::sun_moment_mixed:
            return "sun_moment_mixed";
        case ProbeFlag::site_unknown:
            return "site_unknown";
    }
    return "unknown";
}

std::optional<ProbeFlag> parse_probe_flag(std::string_view name) {
    for (const ProbeFlag flag : kAllProbeFlags) {
        if (name == to_string(flag)) return flag;
    }
    return std::nullopt;
}

void add_flag(std::vector<std::string>& flags, const std::string& name) {
    if (std::find(flags.begin(), flags.end(), name) == flags.end()) flags.push_back(name);
}

void add_flag(std::vector<std::string>& flags, ProbeFlag flag) { add_flag(flags, std::string(to_string(flag))); }

bool has_flag(const std::vector<std::string>& flags, ProbeFlag flag) {
    return std::find(flags.begin(), flags.end(), to_string(flag)) != flags.end();
}

std::string join_flags(const std::vector<std::string>& flags) {
    std::string out;
    for (const auto& f : flags) out += (out.empty() ? "" : ",") + f;
    return out.empty() ? "none" : out;
}

}  // namespace skyprobe
