#include "skyprobe/base/host_port.hpp"

#include <algorithm>
#include <cctype>
#include <stdexcept>

namespace skyprobe {

namespace {

bool is_digit(char ch) { return ch >= '0' && ch <= '9'; }

}  // namespace

bool valid_host(const std::string& host) {
    if (host.empty() || host.size() > 253) return false;
    return std::all_of(host.begin(), host.end(), [](char ch) {
        return std::isalnum(static_cast<unsigned char>(ch)) || ch == '.' || ch == '-' || ch == ':';
    });
}

std::pair<std::string, std::string> split_host(const std::string& text, const std::string& whole) {
    if (!text.empty() && text[0] == '[') {
        const auto close = text.find(']');
        if (close == std::string::npos) throw std::invalid_argument("\"" + whole + "\": missing ']' after IPv6 host");
        std::string host = text.substr(1, close - 1);
        std::string rest = text.substr(close + 1);
        if (!rest.empty() && rest[0] != ':') throw std::invalid_argument("\"" + whole + "\": expected ':' after ']'");
        return {host, rest.empty() ? std::string() : rest.substr(1)};
    }
    const auto colon = text.find(':');
    if (colon == std::string::npos) return {text, {}};
    return {text.substr(0, colon), text.substr(colon + 1)};
}

int parse_port_number(const std::string& text, const std::string& whole, bool allow_zero) {
    if (text.empty() || text.size() > 5 || !std::all_of(text.begin(), text.end(), is_digit))
        throw std::invalid_argument("\"" + whole + "\": port \"" + text + "\" is not a number between " +
                                    (allow_zero ? "0" : "1") + " and 65535");
    const int v = std::stoi(text);
    if (v > 65535 || (!allow_zero && v == 0))
        throw std::invalid_argument("\"" + whole + "\": port " + text + " is not between " + (allow_zero ? "0" : "1") +
                                    " and 65535");
    return v;
}

}  // namespace skyprobe
