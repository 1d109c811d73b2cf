#include "skyprobe/config/config.hpp"

namespace skyprobe {

namespace {

nlohmann::json mqtt_json(const MqttConfig& m) {
    using nlohmann::json;
    auto path = [](const std::optional<std::filesystem::path>& p) { return p ? json(p->string()) : json(nullptr); };
    json tls = nullptr;
    if (m.tls)
        tls = {{"ca_file", m.tls->ca_file.string()},
               {"cert_file", path(m.tls->cert_file)},
               {"key_file", path(m.tls->key_file)}};
    return {{"host", m.host},
            {"port", m.port},
            {"base_topic", m.base_topic},
            {"home_assistant_discovery", m.home_assistant_discovery},
            {"username", m.username ? json(*m.username) : json(nullptr)},
            {"password_file", path(m.password_file)},
            {"tls", tls}};
}

}  // namespace

nlohmann::json to_json(const DaemonConfig& c) {
    using nlohmann::json;
    auto optional_string = [](const auto& v) -> json { return v ? json(*v) : json(nullptr); };
    const CameraConfig& cam = c.camera;
    json j = {
        {"site",
         {{"latitude_deg", c.site.site.latitude_deg},
          {"longitude_deg", c.site.site.longitude_deg},
          {"elevation_m", c.site.site.elevation_m},
          {"time_zone", c.site.time_zone}}},
        {"camera",
         {{"backend", cam.backend},
          {"port", cam.port},
          {"model", cam.model},
          {"thresholds",
           {{"underexposed_dn", cam.thresholds.underexposed_dn},
            {"saturated_dn", cam.thresholds.saturated_dn},
            {"reference_white_level_dn", cam.thresholds.reference_white_level_dn},
            {"tolerance_pixels", cam.thresholds.tolerance_pixels}}},
          {"strategy", cam.strategy},
          {"max_exposure_s", cam.max_exposure_s},
          {"iso", cam.iso},
          {"max_iso", cam.max_iso ? json(*cam.max_iso) : json(nullptr)},
          {"long_exposure_cap_s", cam.long_exposure_cap_s},
          {"simulator",
           {{"scene", cam.simulator.scene},
            {"seed", cam.simulator.seed},
            {"width_px", cam.simulator.width_px},
            {"height_px", cam.simulator.height_px},
            {"timing", cam.simulator.timing}}}}},
        {"calibration_file", c.calibration_file ? json(c.calibration_file->string()) : json(nullptr)},
        {"schedule",
         {{"interval_s", c.schedule.interval_s},
          {"min_sun_elevation_deg", c.schedule.min_sun_elevation_deg},
          {"min_valid_sky_fraction", c.schedule.min_valid_sky_fraction}}},
        {"clock",
         {{"speed", c.clock.speed},
          {"start", c.clock.start ? json(format_iso8601_utc(*c.clock.start)) : json(nullptr)}}},
        {"storage",
         {{"data_dir", c.storage.data_dir.string()},
          {"min_free_bytes", c.storage.min_free_bytes},
          {"max_age_days", c.storage.max_age_days ? json(*c.storage.max_age_days) : json(nullptr)},
          {"keep_raw_days", c.storage.keep_raw_days}}},
        {"http",
         {{"listen", c.http.listen},
          // A token read from its file stays there: the effective config is printed and logged.
          {"control_token", c.http.control_token_from_file ? json(nullptr) : optional_string(c.http.control_token)},
          {"control_token_file", optional_string(c.http.control_token_file)},
          {"worker_nice", c.http.worker_nice},
          {"download_bytes_per_s", c.http.download_bytes_per_s},
          {"max_connections", c.http.max_connections},
          {"max_header_bytes", c.http.max_header_bytes},
          {"max_body_bytes", c.http.max_body_bytes},
          {"header_timeout_s", c.http.header_timeout_s}}},
        {"mqtt", c.mqtt ? mqtt_json(*c.mqtt) : json(nullptr)},
        {"products",
         {{"ground_albedo", c.products.ground_albedo ? json(*c.products.ground_albedo) : json(nullptr)},
          {"sunshine_threshold_lx", c.products.sunshine_threshold_lx},
          {"max_gap_s", c.products.max_gap_s},
          {"backfill_at_start", c.products.backfill_at_start}}},
        {"logging", {{"level", c.logging.level}, {"format", c.logging.format}}},
    };
    return j;
}

bool operator==(const DaemonConfig& a, const DaemonConfig& b) {
    // Every field appears in to_json; comparing there keeps this in step with new keys. Clock
    // starts are compared exactly (to_json rounds them to milliseconds).
    return to_json(a) == to_json(b) && a.clock.start == b.clock.start;
}

}  // namespace skyprobe
