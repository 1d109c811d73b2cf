// The camera port grammar of the libgphoto2 backend: "auto", "usb:BUS,DEV" or
// "ptpip:HOST[:PORT[:EVENTPORT]]". The config validates camera.port with it.
#pragma once

#include <string>

namespace skyprobe {

struct CameraPort {
    enum class Kind { automatic, usb, ptpip };
    Kind kind = Kind::automatic;
    int usb_bus = 0;
    int usb_device = 0;
    std::string host;
    int port = 15740;               // PTP/IP command/data connection
    int event_port = 15740;         // PTP/IP event connection
    std::string to_string() const;  // canonical form; parses back to the same value
};
// Throws std::invalid_argument naming the text and the accepted forms.
CameraPort parse_camera_port(const std::string& text);

}  // namespace skyprobe
