#include "probe_json.hpp"

#include "skyprobe/hdr/probe_json.hpp"

namespace skyprobe::cli {

nlohmann::json probe_result_json(const PipelineResult& result) {
    const ProbeMetadata& m = result.probe.metadata;
    nlohmann::json frames = nlohmann::json::array();
    for (const auto& f : m.frames) frames.push_back(frame_json(f));
    const StageTimings& c = result.cpu;
    nlohmann::json j{
        {"strategy", m.strategy},
        {"frames", frames},
        {"flags", m.flags},
        {"capture_s", result.capture_s},
        {"capture_start", format_iso8601_utc(m.capture_start)},
        {"capture_end", format_iso8601_utc(m.capture_end)},
        // The sun's region is as seen at sun_reference_time, the rest of the sky at sky_reference_time.
        {"sky_reference_time", format_iso8601_utc(m.sky_reference_time)},
        {"sun_reference_time", format_iso8601_utc(m.sun_reference_time)},
        {"cpu_ms",
         {{"analysis", c.analysis_ms},
          {"merge", c.merge_ms},
          {"demosaic", c.demosaic_ms},
          {"write", c.write_ms},
          {"total", c.analysis_ms + c.merge_ms + c.demosaic_ms + c.write_ms}}},
        {"sun", {{"azimuth_deg", m.sun.azimuth_deg}, {"elevation_deg", m.sun.elevation_deg}}},
        {"motion_dropped_samples", m.motion_dropped_samples},
        {"calibration_id", m.calibration_id},
        {"width_px", result.probe.width_px},
        {"height_px", result.probe.height_px},
    };
    if (result.summary.valid()) {
        j["planning"] = planning_json(result.summary);
    }
    return j;
}

}  // namespace skyprobe::cli
