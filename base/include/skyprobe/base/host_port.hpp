// The host and port grammar the programs' addresses share (an HTTP listen address, a PTP/IP
// camera, an MQTT broker): a host name, an IPv4 address or a bracketed IPv6 address, and decimal
// ports. Errors name the whole text they were found in.
#pragma once

#include <string>
#include <utility>

namespace skyprobe {

// Letters, digits, '.', '-' and ':' (an IPv6 address without its brackets); 1 to 253 characters.
bool valid_host(const std::string& host);
// Splits "HOST:REST" or "[V6]:REST" into the host (without brackets) and the text after the ':'
// following it (empty when there is none). Throws std::invalid_argument naming `whole`.
std::pair<std::string, std::string> split_host(const std::string& text, const std::string& whole);
// A decimal port in [1, 65535] ([0, 65535] with `allow_zero`). Throws std::invalid_argument
// naming `whole`.
int parse_port_number(const std::string& text, const std::string& whole, bool allow_zero);

}  // namespace skyprobe
