// skyprobe: the command-line tool. Only dispatches to the subcommands.
#include <cstdio>
#include <exception>
#include <stdexcept>
#include <string>

#include "commands.hpp"
#include "skyprobe/base/options.hpp"
#include "skyprobe/version.hpp"

namespace {

struct Command {
    const char* name;
    int (*run)(const skyprobe::cli::Args&);
    const char* summary;
};

constexpr Command kCommands[] = {
    {"simulate", skyprobe::cli::cmd_simulate, "render one raw frame of a simulated sky (DNG + truth + calibration)"},
    {"capture", skyprobe::cli::cmd_capture, "capture one HDR probe with an exposure strategy"},
    {"merge", skyprobe::cli::cmd_merge, "merge raw files from disk into a probe"},
    {"products", skyprobe::cli::cmd_products, "print a probe's sky products (illuminance, sun, clouds) as JSON"},
    {"export", skyprobe::cli::cmd_export, "export a probe as a lat-long environment map and a sun light"},
    {"backfill", skyprobe::cli::cmd_backfill,
     "give an archive's old probes their sky products (EXR header and catalog)"},
    {"bench", skyprobe::cli::cmd_bench, "benchmark run time against error on simulated scenes"},
    {"config", skyprobe::cli::cmd_config, "config check FILE: print the effective config or its errors"},
    {"emulate-camera", skyprobe::cli::cmd_emulate_camera, "run the PTP/IP camera emulator on 127.0.0.1"},
};

void usage(std::FILE* out) {
    std::fprintf(out, "usage: skyprobe COMMAND [OPTIONS]\n\ncommands:\n");
    for (const auto& c : kCommands) std::fprintf(out, "  %-15s %s\n", c.name, c.summary);
    std::fprintf(out, "\n`skyprobe COMMAND --help` describes a command's options; `skyprobe --version` the build.\n");
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    const std::string name = argv[1];
    if (name == "--help" || name == "-h" || name == "help") {
        usage(stdout);
        return 0;
    }
    if (name == "--version") {
        std::printf("skyprobe %s (git %s)\n", skyprobe::kVersion, skyprobe::kGitRevision);
        return 0;
    }
    for (const auto& c : kCommands) {
        if (name == c.name) {
            try {
                return c.run(skyprobe::cli::Args(argv + 2, argv + argc));
            } catch (const skyprobe::cli::UsageError& e) {
                std::fprintf(stderr, "skyprobe %s: %s\n", c.name, e.what());
                return 2;
            } catch (const std::invalid_argument& e) {
                std::fprintf(stderr, "skyprobe %s: %s\n", c.name, e.what());
                return 2;
            } catch (const std::exception& e) {
                std::fprintf(stderr, "skyprobe %s: error: %s\n", c.name, e.what());
                return 1;
            }
        }
    }
    std::fprintf(stderr, "skyprobe: unknown command '%s'\n", name.c_str());
    usage(stderr);
    return 2;
}
