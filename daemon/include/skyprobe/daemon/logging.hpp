// The daemon's spdlog setup: stderr (the journal under systemd), text or JSON lines.
#pragma once

#include <string>

namespace skyprobe::daemon {

// level: trace|debug|info|warn|error|critical|off; format: text|json. Throws std::invalid_argument
// naming the bad value.
void configure_logging(const std::string& level, const std::string& format);

}  // namespace skyprobe::daemon
