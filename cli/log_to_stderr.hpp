// The subcommands' logs go to stderr, so stdout carries only what a command prints (JSON, tables).
#pragma once

#include <string>

namespace skyprobe::cli {

void log_to_stderr(const std::string& logger_name);

}  // namespace skyprobe::cli
