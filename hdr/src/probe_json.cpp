#include "skyprobe/hdr/probe_json.hpp"

#include <string>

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

nlohmann::json planning_json(const SkyRadianceSummary& s) {
    return {{"captured_at_ns", std::to_string(s.captured_at.time_since_epoch().count())},
            {"low_dn_per_exposure", s.low_dn_per_exposure},
            {"high_dn_per_exposure", s.high_dn_per_exposure},
            {"peak_dn_per_exposure", s.peak_dn_per_exposure},
            {"peak_is_lower_bound", s.peak_is_lower_bound},
            {"beyond_disc_dn_per_exposure", s.beyond_disc_dn_per_exposure},
            {"disc_zone_sites", s.disc_zone_sites},
            {"brightest_site_dn_per_exposure", s.brightest_site_dn_per_exposure},
            {"white_level_dn", s.white_level_dn}};
}

SkyRadianceSummary planning_from_json(const nlohmann::json& j) {
    SkyRadianceSummary s;
    s.captured_at = UtcTime{Duration{std::stoll(j.at("captured_at_ns").get<std::string>())}};
    s.low_dn_per_exposure = j.at("low_dn_per_exposure").get<double>();
    s.high_dn_per_exposure = j.at("high_dn_per_exposure").get<double>();
    s.peak_dn_per_exposure = j.at("peak_dn_per_exposure").get<double>();
    s.peak_is_lower_bound = j.at("peak_is_lower_bound").get<bool>();
    s.beyond_disc_dn_per_exposure = j.value("beyond_disc_dn_per_exposure", 0.0);
    s.disc_zone_sites = j.value("disc_zone_sites", std::uint64_t{0});
    s.brightest_site_dn_per_exposure = j.value("brightest_site_dn_per_exposure", 0.0);
    s.white_level_dn = j.value("white_level_dn", 0);
    return s;
}

}  // namespace skyprobe
