// What a probe's flags say, and their names: the one list of them. A probe carries its flags by
// name (in the EXR header, the catalog, the API and the CLI's JSON), so a file written with a
// name this list no longer has still reads; the code adds, tests and joins them through ProbeFlag.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace skyprobe {

enum class ProbeFlag {
    sun_clipped,           // the sun (or the sky around it) saturated even in the shortest frame
    shadows_underexposed,  // some sky had no frame long enough to lift it above the floor
    sky_saturated,         // sky away from the sun saturated in every frame
    frame_limit_reached,   // the strategy stopped at its frame limit, not because it was done
    fell_back_to_paper,    // the predictive plan gave way to metering
    plan_extended,         // the predictive plan took frames beyond the ones it planned
    long_exposure,         // a frame beyond camera.max_exposure_s (the ISO ran out): clouds blur in it
    numeric_fallback,      // some pixels took the merge's numeric fallback
    sun_moment_mixed,      // the sun region's frames disagreed on its moment (probe.hpp)
    site_unknown,          // no site: no ephemeris, no sun region
};

inline constexpr ProbeFlag kAllProbeFlags[] = {
    ProbeFlag::sun_clipped,         ProbeFlag::shadows_underexposed, ProbeFlag::sky_saturated,
    ProbeFlag::frame_limit_reached, ProbeFlag::fell_back_to_paper,   ProbeFlag::plan_extended,
    ProbeFlag::long_exposure,       ProbeFlag::numeric_fallback,     ProbeFlag::sun_moment_mixed,
    ProbeFlag::site_unknown,
};

const char* to_string(ProbeFlag flag);
// The flag of that name; empty for a name that is none of them.
std::optional<ProbeFlag> parse_probe_flag(std::string_view name);

// Adds `flag` unless the list has it already (the first addition keeps its place).
void add_flag(std::vector<std::string>& flags, ProbeFlag flag);
// The same for a name taken from another list (a fallback strategy's flags).
void add_flag(std::vector<std::string>& flags, const std::string& name);
bool has_flag(const std::vector<std::string>& flags, ProbeFlag flag);
// "a,b" for the logs; "none" for no flags.
std::string join_flags(const std::vector<std::string>& flags);

}  // namespace skyprobe
