// Real cameras through libgphoto2: a Camera that opens a camera by port (`usb:BUS,DEV`,
// `ptpip:HOST[:PORT[:EVENTPORT]]` or `auto`), lists what the camera itself offers, captures by
// trigger with its own deadline, downloads into memory, deletes from the card, decodes through
// LibRaw and checks that the camera really used the requested settings.
#pragma once

#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/camera.hpp"
#include "skyprobe/base/clock.hpp"

namespace skyprobe {

// libgphoto2's camera abilities and port lists, loaded once per process (every load leaks inside
// libgphoto2). The owner (the daemon, the CLI, a test) creates one and passes it to every camera.
// libgphoto2 writes settings under $HOME: the process needs a writable home. Creating one
// ignores SIGPIPE process-wide (if it has the default action): libgphoto2's PTP/IP driver writes
// with write(), and a camera dropping the connection must not kill the process.
class Gphoto2Context {
public:
    Gphoto2Context();  // throws CameraError(protocol) when libgphoto2 cannot load its lists
    ~Gphoto2Context();
    Gphoto2Context(const Gphoto2Context&) = delete;
    Gphoto2Context& operator=(const Gphoto2Context&) = delete;

    struct Detected {
        std::string model;
        std::string port;  // e.g. "usb:001,007"
    };
    // Cameras connected now. Reloads the port list first: after a USB reset a camera can come
    // back at a new bus address, which the old list does not have.
    std::vector<Detected> autodetect();

    struct Impl;
    Impl& impl() { return *impl_; }

private:
    std::unique_ptr<Impl> impl_;
};

struct Gphoto2Options {
    std::string port = "auto";  // usb:BUS,DEV | ptpip:HOST[:PORT[:EVENTPORT]] | auto
    std::string model;          // empty: the detected model ("PTP/IP Camera" for ptpip:)
    // The capture deadline is 2 x exposure + this: covers shutter lag, card write and transfer.
    double transfer_budget_s = 15.0;
    double event_poll_s = 0.002;  // how often the event loop polls the camera
    // Settings read back from the raw's EXIF may differ from the request by this much before the
    // frame counts as taken at other settings (nominal vs. exact values, EXIF rationals).
    double setting_tolerance_stops = 1.0 / 6.0;
    // Software metering (when the camera has no Av mode): the mean raw level to aim at, as a
    // fraction of the raw range, and how many test frames may be taken.
    double metering_target_fraction = 0.18;
    int metering_max_test_frames = 3;
    // The raw frame size (the calibration's). 0: learnt at open from one dark test frame (the
    // narrowest aperture, shortest shutter, lowest ISO), since PTP does not say it up front.
    // Frames of another size are a CameraError(protocol).
    int frame_width_px = 0;
    int frame_height_px = 0;
};

// Where the real time of the last frame went (seconds, measured on the camera's clock and
// converted to real time). wait_s includes the camera's own exposure and card write; the rest is
// the backend and libgphoto2.
struct Gphoto2FrameTiming {
    double settings_s = 0.0;  // writing the widgets (skipped when the camera already holds the value)
    double trigger_s = 0.0;   // gp_camera_trigger_capture
    double wait_s = 0.0;      // the event loop until ObjectAdded and CaptureComplete
    double download_s = 0.0;  // gp_camera_file_get into memory
    double delete_s = 0.0;    // gp_camera_file_delete
    double decode_s = 0.0;    // LibRaw decode and the EXIF check
    int widgets_written = 0;
    int widgets_unchanged = 0;  // not written: the camera already held the value (verified by EXIF)
};

// How the backend drives the camera's controls; chosen from the widgets the camera exposes.
enum class Gphoto2Family { canon_eos, nikon, generic_ptp };
const char* to_string(Gphoto2Family family);

class Gphoto2Camera final : public Camera {
public:
    // Opens and initialises the camera; throws CameraError (disconnected when it is not there or
    // another process holds it, with a message saying what to do).
    // The clock stamps frames and runs the capture deadline; it must run (not a ManualClock):
    // a real camera works in real time.
    Gphoto2Camera(Gphoto2Context& context, Gphoto2Options options, Clock& clock);
    ~Gphoto2Camera() override;

    CameraIdentity identity() const override;
    CameraCapabilities capabilities() const override;
    // shutter_s empty: aperture priority when the camera offers it, else software metering
    // (test frames at the camera's own speeds, scaled to metering_target_fraction).
    // av_longest_shutter_s caps the metered shutter. A camera's Av mode has no such cap, so: an
    // Av frame longer than the cap is replaced by a manual frame at the longest listed shutter
    // within it, and while the sky stays that dim the next Av requests go straight to that manual
    // frame (no long exposure at all); once such a frame is brighter than the metering target the
    // camera meters again. Software metering never tries a shutter beyond the cap.
    RawFrame capture(const CaptureRequest& request) override;

    const std::string& port() const;  // the port really opened (autodetect resolves "auto")
    Gphoto2Family family() const;
    // True when the last Av capture was metered in software rather than by the camera.
    bool last_capture_metered_in_software() const;
    // True when the last Av capture hit CaptureRequest::av_longest_shutter_s: the frame was taken
    // in manual at the longest listed shutter within the cap instead.
    bool last_capture_capped() const;
    Gphoto2FrameTiming last_frame_timing() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

// libgphoto2 result code -> the CameraError kind that decides the recovery step.
CameraError::Kind gphoto2_error_kind(int gp_result);

// Widget choices as cameras print them, parsed without the C library's locale ("0,0100s" from a
// German locale parses like "0.0100s"). Empty for choices that are not a value (Bulb, Auto, ...).
std::optional<double> parse_shutter_choice(const std::string& choice);  // "1/8000", "0.0100s", "30", "2.5"
std::optional<double> parse_aperture_choice(const std::string& choice);  // "f/5.6", "5.6", "F5.6"
std::optional<int> parse_iso_choice(const std::string& choice);          // "400", "ISO 400"

}  // namespace skyprobe
