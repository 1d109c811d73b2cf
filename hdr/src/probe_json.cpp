#include "skyprobe/hdr/probe_json.hpp"

namespace skyprobe {

nlohmann::json frame_json(const FrameRecord& f) {
    return {{"f_number", f.settings.f_number},
            {"shutter_s", f.settings.shutter_s},
            {"iso", f.settings.iso},
            {"exposure_start", format_iso8601_utc(f.exposure_start)},
            {"exposure_end", format_iso8601_utc(f.exposure_end)},
            {"saturated_sky_fraction", f.saturated_sky_fraction},
            {"underexposed_sky_fraction", f.underexposed_sky_fraction},
            {"reason", f.reason}};
}

}  // namespace skyprobe
