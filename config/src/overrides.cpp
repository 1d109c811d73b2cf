#include <map>

#include "skyprobe/config/config.hpp"

namespace skyprobe {

DaemonConfig apply_overrides(const DaemonConfig& base, const ConfigOverrides& o) {
    DaemonConfig c = base;
    std::map<std::string, std::string> option_of;
    std::vector<ConfigProblem> problems;
    if (o.data_dir) {
        c.storage.data_dir = *o.data_dir;
        option_of["storage.data_dir"] = "--data-dir";
    }
    if (o.listen) {
        c.http.listen = *o.listen;
        option_of["http.listen"] = "--listen";
    }
    if (o.camera) {
        c.camera.backend = o.camera->empty() ? "sim" : *o.camera;
        option_of["camera.backend"] = "--camera";
    }
    if (o.clock_speed) {
        c.clock.speed = *o.clock_speed;
        option_of["clock.speed"] = "--clock-speed";
    }
    if (o.clock_start) {
        option_of["clock.start"] = "--clock-start";
        try {
            c.clock.start = parse_iso8601(*o.clock_start);
        } catch (const std::exception& e) {
            problems.push_back({"clock.start", std::string("must be an ISO-8601 time with a zone: ") + e.what()});
        }
    }
    for (auto& p : validate_config(c)) problems.push_back(std::move(p));
    if (problems.empty()) return c;
    for (auto& p : problems)
        if (auto it = option_of.find(p.key_path); it != option_of.end()) p.key_path += " (" + it->second + ")";
    throw ConfigError("command line", std::move(problems));
}

}  // namespace skyprobe
