// A PTP/IP camera (ISO 15740 over CIPA DC-005) on 127.0.0.1, so the real libgphoto2 ptp2 driver
// ("PTP/IP Camera") can be driven end to end without hardware. Both the command and the event
// channel are accepted on one listening port: address it as `ptpip:127.0.0.1:N:N`.
//
// Each capture renders a frame through the FrameSource at the settings the camera holds (as set
// through SetDevicePropValue, or metered in aperture priority) and stores it as a DNG object that
// GetObjectInfo/GetObject/DeleteObject then serve. Faults can be injected on demand.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "skyprobe/capture/camera.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/simulator.hpp"

namespace skyprobe::emulator {

// Renders one raw frame at exactly these settings (the emulator has already chosen them from its
// own lists). The returned frame's `settings` must be the ones given: they become the DNG's EXIF.
using FrameSource = std::function<RawFrame(const ExposureSettings& settings)>;

// A linear test scene for protocol tests and benchmarks: sensor radiance rises left to right from
// `low` to `high` (DN per unit exposure_factor, see camera.hpp), and DN = black + radiance x
// exposure_factor(settings), clipped at white, so every frame says exactly what it was exposed at.
struct TestPattern {
    int width_px = 64;
    int height_px = 48;
    double low_dn_per_exposure = 2.0e4;
    double high_dn_per_exposure = 2.0e6;
    int black_level_dn = 512;
    int white_level_dn = 16383;
};
FrameSource test_pattern_source(const TestPattern& pattern);
// The simulator's sky: each frame is rendered at the clock's current time (the exposure starts
// when the emulator renders it). Both must outlive the source.
FrameSource simulator_source(const SimulatedCamera& simulator, Clock& clock);

enum class Fault {
    drop_mid_transfer,    // GetObject: half the data, then both connections are closed
    no_capture_complete,  // InitiateCapture: ObjectAdded is sent, CaptureComplete never is
    device_busy,          // InitiateCapture answers DeviceBusy
    stall_transfer,       // GetObject: half the data, then silence for `stall_s`
    refuse_property,      // SetDevicePropValue answers InvalidDevicePropValue
    ignore_property,      // SetDevicePropValue answers OK but keeps the old value
    av_not_metered,       // InitiateCapture in aperture priority exposes at the held shutter (no metering)
};
const char* to_string(Fault fault);
// Names as printed by to_string; throws std::invalid_argument listing the allowed names.
Fault parse_fault(const std::string& name);
std::vector<Fault> all_faults();

struct EmulatorOptions {
    std::uint16_t port = 0;  // 0: an ephemeral port (see PtpIpEmulator::port())
    std::string friendly_name = "Skyprobe Emulator";
    // Neutral strings: libgphoto2 takes vendor code paths on "Canon", "Nikon", "Fuji", ...
    std::string manufacturer = "Skyprobe Emulator";
    std::string model = "PTP/IP Sky Camera";
    std::string serial = "SKY00001";
    // Empty lists take the 1/3-stop scales: shutter 1/8000..30 s (as PTP's 0.0001 s units can
    // hold them), f/2.8..f/22, ISO 100..6400.
    std::vector<double> shutter_speeds_s;
    std::vector<double> f_numbers;
    std::vector<int> isos;
    bool aperture_priority = true;  // ExposureProgramMode offers "A" (the emulator meters)
    ExposureSettings initial{8.0, 1.0 / 100.0, 100};
    // Real seconds the emulator waits per second of exposure (0: no wait).
    double real_seconds_per_exposure_second = 1.0;
    // Real seconds added before each GetObject's data, like a camera's card/USB latency.
    double transfer_s = 0.0;
    // How long stall_transfer stays silent; longer than libgphoto2's 2.5 s PTP/IP read timeout.
    double stall_s = 4.0;
};

struct EmulatorStats {
    int connections = 0;   // command channels accepted
    int captures = 0;      // frames rendered
    int downloads = 0;     // GetObject transfers completed
    int deletes = 0;
    int objects_on_card = 0;
    int busy_answers = 0;
    // Time the emulator itself spent on the last capture (exposure wait, rendering, DNG encoding)
    // and the last download's simulated transfer delay: what a benchmark subtracts to get the
    // backend's own overhead.
    double last_capture_emulator_s = 0.0;
    double last_transfer_delay_s = 0.0;
    ExposureSettings last_settings;
};

class PtpIpEmulator {
public:
    PtpIpEmulator(EmulatorOptions options, FrameSource source);
    ~PtpIpEmulator();
    PtpIpEmulator(const PtpIpEmulator&) = delete;
    PtpIpEmulator& operator=(const PtpIpEmulator&) = delete;

    // Binds 127.0.0.1:port and starts serving; throws std::runtime_error naming the port.
    void start();
    // Closes every connection and joins every thread. Idempotent.
    void stop();
    std::uint16_t port() const;
    std::string gphoto2_port() const;  // "ptpip:127.0.0.1:N:N"

    // The next `times` occasions of the fault happen (times < 0: every occasion until cleared).
    void inject(Fault fault, int times = 1);
    void clear_faults();
    // Closes the current session's connections, as if the camera had been switched off.
    void disconnect();

    // Sets the camera's exposure as someone at the camera would, behind the initiator's back.
    // Each value must be one the camera lists; throws std::invalid_argument otherwise.
    void turn_dials(const ExposureSettings& settings);

    EmulatorStats stats() const;
    ExposureSettings current_settings() const;
    // The values the camera lists (after quantisation to PTP units).
    CameraCapabilities capabilities() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace skyprobe::emulator
