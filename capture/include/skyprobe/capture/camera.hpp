// The one camera interface: the simulator, the libgphoto2 backend and the PTP/IP emulator's
// renderer all sit behind it, and the daemon never knows which it has.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "skyprobe/base/clock.hpp"

namespace skyprobe {

enum class CfaColor : std::uint8_t { red = 0, green = 1, blue = 2 };

// 2x2 Bayer tile, row-major: at[0]=(x0,y0) at[1]=(x1,y0) at[2]=(x0,y1) at[3]=(x1,y1).
struct CfaPattern {
    std::array<CfaColor, 4> at{CfaColor::red, CfaColor::green, CfaColor::green, CfaColor::blue};
    static CfaPattern rggb() { return {}; }
    CfaColor color(int x, int y) const { return at[static_cast<std::size_t>((y & 1) * 2 + (x & 1))]; }
    std::string name() const;                              // "RGGB", "BGGR", ...
    static CfaPattern from_name(const std::string& name);  // throws std::invalid_argument
    bool operator==(const CfaPattern&) const = default;
};

struct ExposureSettings {
    double f_number = 4.0;
    double shutter_s = 1.0;
    int iso = 100;
    bool operator==(const ExposureSettings&) const = default;
};

// What is asked of a camera. shutter_s empty means aperture priority (Av): the camera meters.
struct CaptureRequest {
    CaptureRequest() = default;
    CaptureRequest(double f, std::optional<double> shutter = std::nullopt, int iso_value = 100,
                   std::optional<double> av_longest = std::nullopt)
        : f_number(f), shutter_s(shutter), iso(iso_value), av_longest_shutter_s(av_longest) {}
    double f_number = 4.0;
    std::optional<double> shutter_s;
    int iso = 100;
    // In aperture priority, the longest shutter the camera may pick: a dim sky must not get a
    // 30 s metering frame when the probe allows 2 s (moving clouds blur).
    std::optional<double> av_longest_shutter_s;
};

struct CameraIdentity {
    std::string backend;  // "sim", "gphoto2"
    std::string make;
    std::string model;
    std::string serial;
    bool simulated = false;
};

struct CameraCapabilities {
    std::vector<double> shutter_speeds_s;  // ascending, as the camera lists them
    std::vector<double> f_numbers;         // ascending
    std::vector<int> isos;                 // ascending
    bool aperture_priority = false;        // the camera can meter (Av mode)
    int width_px = 0;
    int height_px = 0;
};

// One raw exposure as the sensor delivered it: linear DN, not demosaiced, not scaled.
struct RawFrame {
    int width_px = 0;
    int height_px = 0;
    std::vector<std::uint16_t> cfa_dn;  // row-major, width_px * height_px
    CfaPattern cfa;
    int black_level_dn = 0;
    int white_level_dn = 16383;
    ExposureSettings settings;  // what the camera really used
    UtcTime exposure_start{};
    UtcTime exposure_end{};
    CameraIdentity camera;

    std::uint16_t at(int x, int y) const {
        return cfa_dn[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px) + static_cast<std::size_t>(x)];
    }
    // The mean signal over the whole frame (what a camera's averaging meter sees); 0 for no pixels.
    double mean_dn_above_black() const;
};

// Errors a camera can raise; the kind decides the recovery step (retry, reopen, reset, ...).
class CameraError : public std::runtime_error {
public:
    enum class Kind {
        busy,              // try again shortly
        timeout,           // no completion within the backend's deadline
        disconnected,      // the device went away
        setting_rejected,  // the camera refused or ignored a setting
        unsupported,       // the request asks for something the camera does not have
        protocol,          // malformed answer
        decode             // the downloaded file could not be decoded
    };
    CameraError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
    Kind kind() const { return kind_; }

private:
    Kind kind_;
};
const char* to_string(CameraError::Kind kind);

class Camera {
public:
    virtual ~Camera() = default;
    virtual CameraIdentity identity() const = 0;
    virtual CameraCapabilities capabilities() const = 0;
    // Takes one frame. Blocks for lag + exposure + transfer on the camera's clock.
    // Settings must be values from capabilities(); anything else throws CameraError(unsupported).
    virtual RawFrame capture(const CaptureRequest& request) = 0;
};

// The nearest value the camera has, in log space (stops), and how many stops the snap moved it.
struct Snapped {
    double value;
    double error_stops;  // log2(value / requested)
};
Snapped snap_shutter(const CameraCapabilities& caps, double shutter_s);
Snapped snap_f_number(const CameraCapabilities& caps, double f_number);
// "1/8000", "0.3", "2", "30" as cameras print them; parses "1/8000" and decimal seconds.
std::string format_shutter(double shutter_s);
double parse_shutter(const std::string& text);  // throws std::invalid_argument
// Standard 1/3-stop scales as real cameras list them.
std::vector<double> standard_shutter_speeds_s(double shortest_s, double longest_s);
std::vector<double> standard_f_numbers(double widest, double narrowest);

// Exposure relative to f/1, 1 s, ISO 100 (linear): t * (100/N^2)... the factor that divides
// DN to give sensor-referred radiance. Vignetting is applied separately (it depends on position).
inline double exposure_factor(const ExposureSettings& s) {
    return s.shutter_s / (s.f_number * s.f_number) * (static_cast<double>(s.iso) / 100.0);
}

}  // namespace skyprobe
