#include "http_views.hpp"

#include <optional>
#include <string>

#include "skyprobe/daemon/service.hpp"
#include "skyprobe/hdr/probe_json.hpp"

namespace skyprobe::daemon {

using nlohmann::json;

namespace {

std::string iso(UtcTime t) { return format_iso8601_utc(t); }

json site_json(const Site& s) {
    return {{"latitude_deg", s.latitude_deg}, {"longitude_deg", s.longitude_deg}, {"elevation_m", s.elevation_m}};
}

json optional_time(const std::optional<UtcTime>& t) { return t ? json(iso(*t)) : json(nullptr); }

// The camera's recovery ladder: where it stands, its last failure, when it tries again.
json recovery_json(const CameraRecoveryStatus& r) {
    const CameraHealth& h = r.health;
    json last_failure = nullptr;
    if (r.ladder && !h.last_error.empty()) {
        last_failure = {{"message", h.last_error},
                        {"kind", h.last_error_kind ? json(to_string(*h.last_error_kind)) : json(nullptr)},
                        {"time", optional_time(r.last_failure_at)}};
    }
    return {{"ladder", r.ladder},
            {"step", r.step},
            {"available", r.ladder ? h.available : true},
            {"port", h.port.empty() ? json(nullptr) : json(h.port)},
            {"consecutive_failures", h.consecutive_failures},
            {"last_failure", last_failure},
            {"last_step", r.last_step ? json(to_string(*r.last_step)) : json(nullptr)},
            {"last_step_at", optional_time(r.last_step_at)},
            {"unavailable_since", optional_time(h.unavailable_since)},
            {"backoff_until", optional_time(h.next_attempt)},
            {"next_retry_at", optional_time(r.next_retry_at)},
            {"sampled_at", optional_time(r.sampled_at)},
            {"steps",
             {{"retry_frame", h.retries},
              {"reopen", h.reopens},
              {"usb_reset", h.usb_resets},
              {"autodetect", h.autodetects},
              {"unavailable", h.unavailable_episodes}}},
            {"recoveries", h.recoveries},
            {"frames_ok", h.frames_ok},
            {"frames_failed", h.frames_failed}};
}

// While sleeping through a night: which rule ended the day and the dawn elevation of the wake-up.
json night_json(const ServiceStatus& s) {
    if (!s.night_rule) return nullptr;
    return {{"rule", to_string(*s.night_rule)}, {"wake_elevation_deg", s.wake_elevation_deg}};
}

// The latest probe not archived because too little of its sky was measured.
json unmeasurable_json(const ServiceStatus& s) {
    if (!s.sky_unmeasurable) return nullptr;
    const UnmeasurableSky& u = *s.sky_unmeasurable;
    return {{"time", iso(u.time)},
            {"frames", u.frames},
            {"sun_elevation_deg", u.sun_elevation_deg},
            {"zenith_cd_m2", u.zenith_cd_m2},
            {"valid_sky_fraction", u.valid_sky_fraction},
            {"message", u.message}};
}

}  // namespace

json probe_json(const ProbeRow& p, bool with_frames) {
    const std::string base = "/api/v1/probes/" + std::to_string(p.id);
    json j{{"id", p.id},
           {"capture_start", iso(p.capture_start)},
           {"capture_end", iso(p.capture_end)},
           {"site", site_json(p.site)},
           {"strategy", p.strategy},
           {"calibration_id", p.calibration_id},
           {"camera", {{"backend", p.camera_backend}, {"model", p.camera_model}, {"simulated", p.simulated}}},
           {"simulated", p.simulated},
           {"flags", p.flags},
           {"frame_count", p.frame_count},
           {"sun", {{"azimuth_deg", p.sun_azimuth_deg}, {"elevation_deg", p.sun_elevation_deg}}},
           {"motion_dropped_samples", p.motion_dropped_samples},
           {"status", to_string(p.status)},
           {"url", base},
           {"exr", {{"url", base + ".exr"}, {"bytes", p.exr_byte_size}, {"sha256", p.exr_sha256}}},
           {"jpeg", p.jpeg_path.empty() ? json(nullptr) : json{{"url", base + ".jpg"}, {"bytes", p.jpeg_byte_size}}}};
    if (with_frames) {
        json frames = json::array();
        for (const auto& f : p.frames) {
            json frame = frame_json(f);
            frame["index"] = f.index;
            frame["raw_kept"] = f.raw_path.has_value();
            frames.push_back(std::move(frame));
        }
        j["frames"] = std::move(frames);
    }
    return j;
}

json status_json(const ServiceStatus& s, const Service& service) {
    std::string detail = to_string(s.state);
    if (s.state == ServiceState::sleeping && s.sleeping_until) detail += " until " + iso(*s.sleeping_until);
    if (s.state == ServiceState::degraded) {
        detail += " (";
        for (std::size_t i = 0; i < s.degraded_reasons.size(); ++i) detail += (i ? ", " : "") + s.degraded_reasons[i];
        detail += ")";
    }
    json j{{"state", to_string(s.state)},
           {"state_detail", detail},
           {"sleeping_until", s.sleeping_until ? json(iso(*s.sleeping_until)) : json(nullptr)},
           {"night", night_json(s)},
           {"dusk_floor_deg", s.dusk_floor_deg ? json(*s.dusk_floor_deg) : json(nullptr)},
           {"degraded_reasons", s.degraded_reasons},
           {"paused", s.paused},
           {"camera",
            {{"backend", s.camera.backend},
             {"make", s.camera.make},
             {"model", s.camera.model},
             {"serial", s.camera.serial},
             {"connected", s.camera_connected},
             {"simulated", s.camera.simulated},
             {"recovery", recovery_json(s.camera_recovery)}}},
           {"last_probe", s.last_probe ? probe_json(*s.last_probe, false) : json(nullptr)},
           {"sky_unmeasurable", unmeasurable_json(s)},
           {"next_probe_at", s.next_probe_at && !s.paused ? json(iso(*s.next_probe_at)) : json(nullptr)},
           {"probes_today", s.probes_today},
           {"time_zone", service.time_zone().name()},
           {"disk",
            {{"free_bytes", s.storage.free_bytes},
             {"min_free_bytes", s.storage.min_free_bytes},
             {"archive_bytes", s.archive_bytes},
             {"degraded", s.storage.degraded}}},
           {"archive",
            {{"closing", s.archive_queue.closing},
             {"writing", s.archive_queue.writing},
             {"writing_since", optional_time(s.archive_queue.writing_since)},
             {"waiting", s.archive_queue.waiting},
             {"max_waiting", s.archive_queue.max_waiting},
             {"handed_off", s.archive_queue.handed_off},
             {"written", s.archive_queue.written},
             {"backlog_waits", s.archive_queue.backlog_waits},
             {"abandoned", s.archive_queue.abandoned},
             {"last_write_s", s.archive_queue.last_write_s}}},
           {"clock",
            {{"now", iso(s.clock_now)},
             {"speed", s.clock_speed},
             {"simulated", s.clock_simulated},
             {"offset_s", s.clock_offset_s},
             {"description", s.clock_simulated ? "simulated clock" : "real clock"},
             {"steps",
              {{"count", s.clock_steps.count},
               {"last_seen_at", optional_time(s.clock_steps.last_seen_at)},
               {"last_amount_s", s.clock_steps.last_amount_s},
               {"captures_resume_at", optional_time(s.clock_steps.captures_resume_at)}}}}},
           {"uptime_s", s.uptime_s},
           {"consecutive_failures", s.consecutive_failures},
           {"last_error", s.last_error ? json{{"time", iso(s.last_error->time)}, {"message", s.last_error->message}}
                                       : json(nullptr)}};
    return j;
}

}  // namespace skyprobe::daemon
