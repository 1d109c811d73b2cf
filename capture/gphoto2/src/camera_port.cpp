#include "skyprobe/capture/camera_port.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

#include "skyprobe/base/host_port.hpp"

namespace skyprobe {

std::string CameraPort::to_string() const {
    switch (kind) {
        case Kind::automatic:
            return "auto";
        case Kind::usb: {
            char buffer[32];
            std::snprintf(buffer, sizeof buffer, "usb:%03d,%03d", usb_bus, usb_device);
            return buffer;
        }
        case Kind::ptpip: {
            const bool v6 = host.find(':') != std::string::npos;
            return "ptpip:" + (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port) + ":" +
                   std::to_string(event_port);
        }
    }
    return "auto";
}

CameraPort parse_camera_port(const std::string& text) {
    const std::string forms = " (expected \"auto\", \"usb:BUS,DEV\" or \"ptpip:HOST[:PORT[:EVENTPORT]]\")";
    CameraPort p;
    if (text == "auto") return p;
    if (text.rfind("usb:", 0) == 0) {
        const std::string rest = text.substr(4);
        const auto comma = rest.find(',');
        auto is_number = [](const std::string& s) {
            return !s.empty() && s.size() <= 3 &&
                   std::all_of(s.begin(), s.end(), [](char ch) { return ch >= '0' && ch <= '9'; });
        };
        if (comma == std::string::npos || !is_number(rest.substr(0, comma)) || !is_number(rest.substr(comma + 1)))
            throw std::invalid_argument("\"" + text + "\": USB ports are usb:BUS,DEV with numbers 0-999" + forms);
        p.kind = CameraPort::Kind::usb;
        p.usb_bus = std::stoi(rest.substr(0, comma));
        p.usb_device = std::stoi(rest.substr(comma + 1));
        return p;
    }
    if (text.rfind("ptpip:", 0) == 0) {
        auto [host, rest] = split_host(text.substr(6), text);
        if (!valid_host(host))
            throw std::invalid_argument("\"" + text + "\": bad PTP/IP host \"" + host + "\"" + forms);
        p.kind = CameraPort::Kind::ptpip;
        p.host = host;
        if (!rest.empty()) {
            const auto colon = rest.find(':');
            p.port = parse_port_number(rest.substr(0, colon), text, false);
            p.event_port = colon == std::string::npos ? p.port : parse_port_number(rest.substr(colon + 1), text, false);
        }
        return p;
    }
    throw std::invalid_argument("\"" + text + "\" is not a camera port" + forms);
}

}  // namespace skyprobe
