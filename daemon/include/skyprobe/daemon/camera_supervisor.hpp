// The service's camera: built on demand by the factory, its recovery ladder sampled between
// probes, reconnected when the ladder's backoff ends, and what the status reports of it. The
// capture loop alone opens, uses and samples the camera; snapshot() and calibration() may be
// called from any thread.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/recovery.hpp"
#include "skyprobe/config/config.hpp"

namespace skyprobe::daemon {

struct CameraSetup {
    CameraSetup() = default;
    CameraSetup(std::unique_ptr<Camera> camera_in, Calibration calibration_in,
                std::function<CameraHealth()> health_in = {}, std::function<bool()> reconnect_in = {})
        : camera(std::move(camera_in)),
          calibration(std::move(calibration_in)),
          health(std::move(health_in)),
          reconnect(std::move(reconnect_in)) {}
    std::unique_ptr<Camera> camera;
    Calibration calibration;
    // The recovery ladder's state for a camera behind one (RecoveringCamera::health()). The
    // capture loop calls it only between probes, because health() waits while a frame is taken;
    // HTTP handlers see the loop's last sample. Empty: the camera's own health() when it is a
    // RecoveringCamera, else the camera has no ladder and counts as always connected (the simulator).
    std::function<CameraHealth()> health;
    // One reconnect attempt when the ladder's backoff has run out (RecoveringCamera::poll_recovery());
    // returns whether the camera is available. The loop calls it at the backoff's end rather than
    // waiting for the next probe slot. Empty: the camera's own poll_recovery() when it is a
    // RecoveringCamera, else none.
    std::function<bool()> reconnect;
};
// Builds the configured camera (simulated for backend "sim"). May throw: the service retries later.
using CameraFactory = std::function<CameraSetup(const DaemonConfig&, Clock&)>;
CameraSetup make_configured_camera(const DaemonConfig& config, Clock& clock);
// The camera's recovery ladder as the capture loop last saw it.
struct CameraRecoveryStatus {
    bool ladder = false;  // false: no recovery ladder (the simulator: always connected)
    CameraHealth health;  // the ladder's counters and state at `sampled_at`
    std::optional<UtcTime> sampled_at;
    // "none" (working), "unavailable" (waiting out the backoff), or while failures are
    // outstanding on an available camera, the highest rung the last attempt climbed.
    std::string step = "none";
    std::optional<RecoveryStep> last_step;  // the highest rung of the latest attempt that climbed one
    std::optional<UtcTime> last_step_at;
    std::optional<UtcTime> last_failure_at;  // when health.last_error was last seen to change
    // While unavailable: the first probe attempt at or after the ladder's backoff, when the
    // reconnect will actually be tried (the ladder only tries when a frame is asked for).
    std::optional<UtcTime> next_retry_at;
    // While unavailable: the loop wakes at the backoff's end to try to reconnect.
    std::uint64_t reconnect_attempts = 0;  // made by the loop between probes
};

// What the status shows of the camera.
struct CameraSnapshot {
    CameraIdentity identity;
    bool connected = false;
    CameraRecoveryStatus recovery;
    bool can_reconnect = false;  // the loop can try a reconnect at the ladder's backoff's end
};

class CameraSupervisor {
public:
    CameraSupervisor(CameraFactory factory, Clock& clock);

    bool is_open() const;
    // Builds the configured camera, logs its ISO range and identity, and samples its ladder.
    // Throws what the factory throws; the camera then counts as unavailable.
    void open(const DaemonConfig& config);
    // A failed open(): the status names the configured backend, not connected.
    void note_open_failed(const DaemonConfig& config);
    // Loop thread only (the one thread that opens the camera), while open.
    Camera& camera() { return *camera_; }
    const Calibration& camera_calibration() const { return *calibration_; }
    // A copy, from any thread; empty until a camera is open.
    std::optional<Calibration> calibration() const;

    // After a probe: a camera without a ladder is connected when its probe succeeded, and not
    // after a disconnect or timeout (a ladder says itself, in sample_health()).
    void note_probe_taken();
    void note_probe_failed(CameraError::Kind kind);

    // Takes the ladder's health (loop thread only, never while a frame is being taken).
    void sample_health();
    // While the ladder waits out a backoff that ends before `plan_at`: when it ends (empty: no
    // reconnect is due before then).
    std::optional<UtcTime> reconnect_due_before(UtcTime plan_at) const;
    // One reconnect attempt through the ladder, then a fresh sample of its health.
    void attempt_reconnect();

    CameraSnapshot snapshot() const;

private:
    CameraFactory factory_;
    Clock& clock_;
    std::unique_ptr<Camera> camera_;               // loop thread only
    std::function<CameraHealth()> health_source_;  // set with camera_, called by the loop only
    std::function<bool()> reconnect_;              // set with camera_, called by the loop only

    mutable std::mutex mutex_;  // everything below
    std::optional<Calibration> calibration_;
    CameraIdentity identity_;
    bool connected_ = false;
    bool has_ladder_ = false;
    bool has_reconnect_ = false;
    CameraRecoveryStatus recovery_;
};

}  // namespace skyprobe::daemon
