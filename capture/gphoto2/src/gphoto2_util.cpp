// Locale-independent parsing of widget choices, libgphoto2 error mapping and the USB reset.
#include <libusb.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <string_view>

#include <spdlog/spdlog.h>

#include "gphoto2_internal.hpp"
#include "skyprobe/capture/camera_port.hpp"
#include "skyprobe/capture/recovery.hpp"

namespace skyprobe {

namespace {

std::string trimmed_lower(const std::string& s) {
    std::size_t b = 0;
    std::size_t e = s.size();
    while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
    while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
    std::string out = s.substr(b, e - b);
    for (char& c : out) {
        c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        // libgphoto2 formats numbers with the process locale: accept a decimal comma.
        if (c == ',') c = '.';
    }
    return out;
}

// A whole string as a positive finite number, in the C locale whatever the process's is.
std::optional<double> positive_number(std::string_view text) {
    double v = 0.0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (text.empty() || ec != std::errc{} || ptr != text.data() + text.size() || !std::isfinite(v) || v <= 0.0) {
        return std::nullopt;
    }
    return v;
}

std::string_view strip_suffix(std::string_view s, std::string_view suffix) {
    if (s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix) s.remove_suffix(suffix.size());
    while (!s.empty() && s.back() == ' ') s.remove_suffix(1);
    return s;
}

}  // namespace

std::optional<double> parse_shutter_choice(const std::string& choice) {
    const std::string s = trimmed_lower(choice);
    std::string_view v = strip_suffix(strip_suffix(s, "sec"), "s");
    if (const auto slash = v.find('/'); slash != std::string_view::npos) {
        const auto num = positive_number(v.substr(0, slash));
        const auto den = positive_number(v.substr(slash + 1));
        if (!num || !den) return std::nullopt;
        return *num / *den;
    }
    // Nikon-style "30\"" for whole seconds.
    if (!v.empty() && v.back() == '"') v.remove_suffix(1);
    return positive_number(v);
}

std::optional<double> parse_aperture_choice(const std::string& choice) {
    std::string s = trimmed_lower(choice);
    std::string_view v = s;
    if (v.rfind("f/", 0) == 0) {
        v.remove_prefix(2);
    } else if (v.rfind("f", 0) == 0) {
        v.remove_prefix(1);
    }
    return positive_number(v);
}

std::optional<int> parse_iso_choice(const std::string& choice) {
    std::string s = trimmed_lower(choice);
    std::string_view v = s;
    if (v.rfind("iso", 0) == 0) v.remove_prefix(3);
    while (!v.empty() && v.front() == ' ') v.remove_prefix(1);
    int iso = 0;
    const auto [ptr, ec] = std::from_chars(v.data(), v.data() + v.size(), iso);
    if (v.empty() || ec != std::errc{} || ptr != v.data() + v.size() || iso <= 0) return std::nullopt;
    return iso;
}

const char* to_string(Gphoto2Family family) {
    switch (family) {
        case Gphoto2Family::canon_eos:
            return "canon_eos";
        case Gphoto2Family::nikon:
            return "nikon";
        case Gphoto2Family::generic_ptp:
            return "generic_ptp";
    }
    return "unknown";
}

CameraError::Kind gphoto2_error_kind(int gp_result) {
    switch (gp_result) {
        case GP_ERROR_CAMERA_BUSY:
            return CameraError::Kind::busy;
        case GP_ERROR_TIMEOUT:
            return CameraError::Kind::timeout;
        case GP_ERROR_IO:
        case GP_ERROR_IO_INIT:
        case GP_ERROR_IO_READ:
        case GP_ERROR_IO_WRITE:
        case GP_ERROR_IO_UPDATE:
        case GP_ERROR_IO_USB_CLEAR_HALT:
        case GP_ERROR_IO_USB_FIND:
        case GP_ERROR_IO_USB_CLAIM:
        case GP_ERROR_IO_LOCK:
        case GP_ERROR_MODEL_NOT_FOUND:
        case GP_ERROR_UNKNOWN_PORT:
        case GP_ERROR_CAMERA_ERROR:
            return CameraError::Kind::disconnected;
        case GP_ERROR_NOT_SUPPORTED:
            return CameraError::Kind::unsupported;
        case GP_ERROR_CORRUPTED_DATA:
            return CameraError::Kind::decode;
        default:
            return CameraError::Kind::protocol;
    }
}

void throw_gphoto2_error(int gp_result, const std::string& what) {
    std::string message = what + ": " + gp_result_as_string(gp_result) + " (" + std::to_string(gp_result) + ")";
    if (gp_result == GP_ERROR_IO_USB_CLAIM) {
        message +=
            ". Another process holds the camera - on a desktop usually gvfs: unmount it with "
            "`gio mount -s gphoto2` and stop the monitor with "
            "`systemctl --user mask --now gvfs-gphoto2-volume-monitor`, then retry";
    } else if (gp_result == GP_ERROR_IO_USB_FIND || gp_result == GP_ERROR_MODEL_NOT_FOUND) {
        message += ". Is the camera on and connected? `gphoto2 --auto-detect` lists what libgphoto2 sees";
    }
    throw CameraError(gphoto2_error_kind(gp_result), message);
}

namespace {

class LibusbResetter final : public UsbResetter {
public:
    Outcome reset(unsigned bus, unsigned address) override {
        libusb_context* usb = nullptr;
        if (const int rc = libusb_init(&usb); rc != 0) {
            return {Result::failed, std::string("libusb_init: ") + libusb_error_name(rc)};
        }
        libusb_device** devices = nullptr;
        const ssize_t count = libusb_get_device_list(usb, &devices);
        libusb_device_handle* handle = nullptr;
        bool found = false;
        int open_rc = LIBUSB_ERROR_NOT_FOUND;
        for (ssize_t i = 0; i < count; ++i) {
            if (libusb_get_bus_number(devices[i]) == bus && libusb_get_device_address(devices[i]) == address) {
                found = true;
                open_rc = libusb_open(devices[i], &handle);
                break;
            }
        }
        if (count >= 0) libusb_free_device_list(devices, 1);
        int reset_rc = open_rc;
        if (open_rc == 0 && handle) {
            reset_rc = libusb_reset_device(handle);
            libusb_close(handle);
        }
        libusb_exit(usb);
        if (!found) return {Result::not_found, ""};
        if (open_rc != 0) {
            return {open_rc == LIBUSB_ERROR_ACCESS ? Result::no_access : Result::failed, libusb_error_name(open_rc)};
        }
        // NOT_FOUND from the reset itself means the device re-enumerated at a new address.
        if (reset_rc == 0) return {Result::reset, ""};
        if (reset_rc == LIBUSB_ERROR_NOT_FOUND) return {Result::re_enumerated, libusb_error_name(reset_rc)};
        return {reset_rc == LIBUSB_ERROR_ACCESS ? Result::no_access : Result::failed, libusb_error_name(reset_rc)};
    }
};

}  // namespace

std::unique_ptr<UsbResetter> make_libusb_resetter() { return std::make_unique<LibusbResetter>(); }

void reset_usb_device(const std::string& port, UsbResetter& usb) {
    CameraPort parsed;
    try {
        parsed = parse_camera_port(port);
    } catch (const std::invalid_argument&) {
    }
    if (parsed.kind != CameraPort::Kind::usb) {
        throw CameraError(CameraError::Kind::unsupported, "cannot USB-reset port '" + port + "': not usb:BUS,DEV");
    }
    const UsbResetter::Outcome outcome = usb.reset(static_cast<unsigned>(parsed.usb_bus),
                                                   static_cast<unsigned>(parsed.usb_device));
    const std::string detail = outcome.detail.empty() ? "" : " (" + outcome.detail + ")";
    switch (outcome.result) {
        case UsbResetter::Result::reset:
        case UsbResetter::Result::re_enumerated:
            spdlog::info("event=usb_reset port={} result={}", port,
                         outcome.result == UsbResetter::Result::reset ? "same_address" : "re_enumerated");
            return;
        case UsbResetter::Result::not_found:
            throw CameraError(CameraError::Kind::disconnected, "no USB device at " + port + " to reset");
        case UsbResetter::Result::no_access:
            throw CameraError(CameraError::Kind::disconnected, "libusb reset of " + port + " refused" + detail +
                                                                   ": permission; see the udev rule in docs/real-rig.md");
        case UsbResetter::Result::failed:
            break;
    }
    throw CameraError(CameraError::Kind::disconnected, "libusb reset of " + port + " failed" + detail);
}

}  // namespace skyprobe
