#include "skyprobe/daemon/camera_supervisor.hpp"

#include <spdlog/spdlog.h>

namespace skyprobe::daemon {

namespace {

// A configured ISO or ISO ceiling the camera does not list: frames get the nearest listed ISO
// (the highest listed below the ceiling), and the log says which.
void log_iso_choice(const CameraConfig& c, const CameraCapabilities& caps) {
    if (caps.isos.empty()) return;
    const int base = nearest_listed_iso(caps.isos, c.iso);
    if (base != c.iso) {
        spdlog::warn(
            "event=iso_unavailable key=camera.iso requested={} used={} note=\"the camera's nearest listed ISO\"", c.iso,
            base);
    }
    const int ceiling = c.max_iso.value_or(kDefaultMaxIso);
    const int highest = highest_listed_iso(caps.isos, base, ceiling);
    if (c.max_iso && highest != *c.max_iso) {
        spdlog::warn(
            "event=iso_unavailable key=camera.max_iso requested={} used={} note=\"the camera's highest listed ISO "
            "at or below it\"",
            *c.max_iso, highest);
    }
    spdlog::info("event=iso_range base_iso={} max_iso={} long_exposure_cap_s={}", base, highest, c.long_exposure_cap_s);
}

// The highest rung whose count grew between two samples of the ladder's health.
std::optional<RecoveryStep> highest_rung_climbed(const CameraHealth& before, const CameraHealth& after) {
    if (after.unavailable_episodes > before.unavailable_episodes) return RecoveryStep::unavailable;
    // A reconnect attempt while unavailable (reopen, autodetect) that failed ends where it began.
    if (!after.available && (after.reopens > before.reopens || after.autodetects > before.autodetects))
        return RecoveryStep::unavailable;
    if (after.autodetects > before.autodetects) return RecoveryStep::autodetect;
    if (after.usb_resets > before.usb_resets) return RecoveryStep::usb_reset;
    if (after.reopens > before.reopens) return RecoveryStep::reopen;
    if (after.retries > before.retries) return RecoveryStep::retry_frame;
    return std::nullopt;
}

}  // namespace

CameraSupervisor::CameraSupervisor(CameraFactory factory, Clock& clock)
    : factory_(factory ? std::move(factory) : CameraFactory(make_configured_camera)), clock_(clock) {}

bool CameraSupervisor::is_open() const {
    std::lock_guard lock(mutex_);
    return camera_ != nullptr;
}

void CameraSupervisor::open(const DaemonConfig& config) {
    CameraSetup setup = factory_(config, clock_);
    const CameraIdentity identity = setup.camera->identity();
    // A real camera behind the recovery ladder may start unavailable: it has capabilities
    // only once it has been opened.
    bool connected = true;
    try {
        log_iso_choice(config.camera, setup.camera->capabilities());
    } catch (const CameraError&) {
        connected = false;
    }
    std::function<CameraHealth()> health = std::move(setup.health);
    std::function<bool()> reconnect = std::move(setup.reconnect);
    if (auto* ladder = dynamic_cast<RecoveringCamera*>(setup.camera.get())) {
        if (!health) health = [ladder] { return ladder->health(); };
        if (!reconnect) reconnect = [ladder] { return ladder->poll_recovery(); };
    }
    {
        std::lock_guard lock(mutex_);
        identity_ = identity;
        connected_ = connected;
        calibration_ = std::move(setup.calibration);
        camera_ = std::move(setup.camera);
        health_source_ = std::move(health);
        reconnect_ = std::move(reconnect);
        has_ladder_ = static_cast<bool>(health_source_);
        has_reconnect_ = static_cast<bool>(reconnect_);
        recovery_ = CameraRecoveryStatus{};
        recovery_.ladder = has_ladder_;
        spdlog::info(
            "event=camera_open backend={} make=\"{}\" model=\"{}\" simulated={} calibration={} "
            "recovery_ladder={}",
            identity.backend, identity.make, identity.model, identity.simulated, calibration_->id, recovery_.ladder);
    }
    sample_health();
}

void CameraSupervisor::note_open_failed(const DaemonConfig& config) {
    std::lock_guard lock(mutex_);
    connected_ = false;
    identity_.backend = config.camera.backend;
    identity_.simulated = config.camera.simulated();
}

std::optional<Calibration> CameraSupervisor::calibration() const {
    std::lock_guard lock(mutex_);
    return calibration_;
}

void CameraSupervisor::note_probe_taken() {
    const CameraIdentity identity = camera_->identity();
    std::lock_guard lock(mutex_);
    if (!has_ladder_) connected_ = true;
    identity_ = identity;
}

void CameraSupervisor::note_probe_failed(CameraError::Kind kind) {
    std::lock_guard lock(mutex_);
    if (!has_ladder_ && (kind == CameraError::Kind::disconnected || kind == CameraError::Kind::timeout)) {
        connected_ = false;
    }
}

void CameraSupervisor::sample_health() {
    if (!health_source_) return;  // no ladder: connected is what the last probe said
    CameraHealth health;
    try {
        health = health_source_();  // outside mutex_: it waits for a frame in progress
    } catch (const std::exception& e) {
        spdlog::error("event=camera_health_failed reason=\"{}\"", e.what());
        return;
    }
    const UtcTime now = clock_.now();
    std::lock_guard lock(mutex_);
    CameraRecoveryStatus& r = recovery_;
    const auto climbed = highest_rung_climbed(r.health, health);
    if (climbed) {
        r.last_step = climbed;
        r.last_step_at = now;
    }
    const bool new_failure = health.consecutive_failures > r.health.consecutive_failures ||
                             health.frames_failed > r.health.frames_failed ||
                             (!health.last_error.empty() && health.last_error != r.health.last_error);
    if (new_failure) r.last_failure_at = now;
    r.health = health;
    r.sampled_at = now;
    if (!health.available) {
        r.step = to_string(RecoveryStep::unavailable);
    } else if (health.consecutive_failures > 0) {
        r.step = r.last_step ? to_string(*r.last_step) : to_string(RecoveryStep::retry_frame);
    } else {
        r.step = "none";
    }
    connected_ = health.available;
}

std::optional<UtcTime> CameraSupervisor::reconnect_due_before(UtcTime plan_at) const {
    std::lock_guard lock(mutex_);
    if (!has_reconnect_ || !recovery_.ladder || recovery_.health.available) return std::nullopt;
    const auto backoff = recovery_.health.next_attempt;
    if (!backoff || *backoff >= plan_at) return std::nullopt;
    return backoff;
}

void CameraSupervisor::attempt_reconnect() {
    {
        std::lock_guard lock(mutex_);
        ++recovery_.reconnect_attempts;
    }
    if (!reconnect_) return;
    bool available = false;
    try {
        available = reconnect_();  // outside mutex_: opening a camera can take seconds
    } catch (const std::exception& e) {
        spdlog::error("event=camera_reconnect_failed reason=\"{}\"", e.what());
    }
    spdlog::log(available ? spdlog::level::info : spdlog::level::warn, "event=camera_reconnect_attempt result={} at={}",
                available ? "available" : "unavailable", format_iso8601_utc(clock_.now()));
    sample_health();
    if (available && camera_) {
        const CameraIdentity identity = camera_->identity();
        std::lock_guard lock(mutex_);
        identity_ = identity;
    }
}

CameraSnapshot CameraSupervisor::snapshot() const {
    std::lock_guard lock(mutex_);
    return {identity_, connected_, recovery_, has_reconnect_};
}

}  // namespace skyprobe::daemon
