// A probe's frame as JSON: the one form `skyprobe capture`/`merge`, the HTTP API and the EXR
// header write (f_number, shutter_s, iso, exposure_start, exposure_end as ISO-8601 UTC, the
// saturated and underexposed sky fractions, the strategy's reason). The planning summary as JSON:
// the one form the EXR header (skyprobe:planning) and `skyprobe capture`/`merge` write.
#pragma once

#include <nlohmann/json.hpp>

#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

nlohmann::json frame_json(const FrameRecord& f);

// captured_at as nanoseconds since the epoch in a string (captured_at_ns), the other fields by name.
nlohmann::json planning_json(const SkyRadianceSummary& s);
// The inverse of planning_json. Fields a summary written before they were recorded lacks
// (white_level_dn, beyond_disc_dn_per_exposure, disc_zone_sites, brightest_site_dn_per_exposure) read
// as 0, unknown to the planner. Throws
// nlohmann::json::exception when a recorded field is missing or of the wrong type.
SkyRadianceSummary planning_from_json(const nlohmann::json& j);

}  // namespace skyprobe
