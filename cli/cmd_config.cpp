// `skyprobe config check FILE`: prints the effective configuration (every default filled in) as
// JSON on stdout and exits 0, or prints every problem, each naming its key path, and exits 2.
#include <iostream>

#include "commands.hpp"
#include "skyprobe/config/config.hpp"
#include "skyprobe/base/options.hpp"

namespace skyprobe::cli {

int cmd_config(const Args& args) {
    const Options options(args, {}, {"--help"});
    if (options.flag("--help")) {
        std::cout << "usage: skyprobe config check FILE\n"
                     "  prints the effective config as JSON (exit 0), or each error with its key path (exit 2)\n";
        return 0;
    }
    const auto& positional = options.positional();
    if (positional.size() != 2 || positional[0] != "check")
        throw UsageError("expected `config check FILE` (see `skyprobe config --help`)");
    return run_config_check(positional[1], std::cout, std::cerr);
}

}  // namespace skyprobe::cli
