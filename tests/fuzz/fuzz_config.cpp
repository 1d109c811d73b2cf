// The daemon's JSON config reader and its schema check, on any text a user may write: every input
// either parses into a config that survives the documented round trip
// (config_from_json(to_json(c)) == c) and re-validates clean, or is refused with a ConfigError.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "skyprobe/config/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    skyprobe::DaemonConfig config;
    try {
        config = skyprobe::parse_config_text(text, "fuzz");
    } catch (const skyprobe::ConfigError&) {
        return 0;
    }
    // The effective config of an accepted file is itself an accepted config, equal to it.
    const skyprobe::DaemonConfig again = skyprobe::config_from_json(skyprobe::to_json(config), "round-trip");
    if (!(again == config)) std::abort();
    if (!skyprobe::validate_config(again).empty()) std::abort();
    return 0;
}
