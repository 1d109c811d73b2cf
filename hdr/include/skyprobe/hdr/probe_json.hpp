// A probe's frame as JSON: the one form `skyprobe capture`/`merge`, the HTTP API and the EXR
// header write (f_number, shutter_s, iso, exposure_start, exposure_end as ISO-8601 UTC, the
// saturated and underexposed sky fractions, the strategy's reason).
#pragma once

#include <nlohmann/json.hpp>

#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

nlohmann::json frame_json(const FrameRecord& f);

}  // namespace skyprobe
