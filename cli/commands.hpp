// Subcommands of the `skyprobe` tool. Each returns the process exit code: 0 success,
// 2 bad usage or bad input (a one-line error on stderr), 1 a failure while running.
#pragma once

#include <string>
#include <vector>

namespace skyprobe::cli {

using Args = std::vector<std::string>;  // the arguments after the subcommand name

int cmd_simulate(const Args& args);
int cmd_capture(const Args& args);
int cmd_merge(const Args& args);
int cmd_products(const Args& args);
int cmd_export(const Args& args);
int cmd_backfill(const Args& args);
int cmd_bench(const Args& args);
int cmd_config(const Args& args);
int cmd_emulate_camera(const Args& args);

}  // namespace skyprobe::cli
