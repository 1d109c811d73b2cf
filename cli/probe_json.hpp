// The JSON object `skyprobe capture` and `skyprobe merge` print for a probe.
#pragma once

#include <nlohmann/json.hpp>

#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe::cli {

// frames (frame_json: f_number, shutter_s, iso, exposure_start, exposure_end, saturated/underexposed
// sky fractions, reason),
// flags, capture_s, cpu_ms by stage (analysis, merge, demosaic, write, total), strategy,
// sun, the planning summary and the probe's size.
nlohmann::json probe_result_json(const PipelineResult& result);

}  // namespace skyprobe::cli
