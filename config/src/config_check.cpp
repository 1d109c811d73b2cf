#include <ostream>

#include "skyprobe/config/config.hpp"

namespace skyprobe {

int run_config_check(const std::filesystem::path& path, std::ostream& out, std::ostream& err) {
    try {
        const DaemonConfig c = load_config(path);
        out << to_json(c).dump(2) << "\n";
        return 0;
    } catch (const ConfigError& e) {
        for (const auto& line : e.lines()) err << e.source() << ": " << line << "\n";
        return 2;
    }
}

}  // namespace skyprobe
