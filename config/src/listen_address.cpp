#include "skyprobe/base/host_port.hpp"
#include "skyprobe/config/config.hpp"

namespace skyprobe {

ListenAddress parse_listen_address(const std::string& text) {
    auto [host, port] = split_host(text, text);
    if (host.empty() || !valid_host(host))
        throw std::invalid_argument("\"" + text +
                                    "\" is not HOST:PORT (e.g. \"127.0.0.1:8080\", \"0.0.0.0:8080\", "
                                    "\"[::1]:8080\")");
    if (port.empty()) throw std::invalid_argument("\"" + text + "\": missing \":PORT\" (e.g. \"127.0.0.1:8080\")");
    return {host, parse_port_number(port, text, true)};
}

}  // namespace skyprobe
