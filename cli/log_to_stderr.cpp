#include "log_to_stderr.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace skyprobe::cli {

void log_to_stderr(const std::string& logger_name) { spdlog::set_default_logger(spdlog::stderr_color_mt(logger_name)); }

}  // namespace skyprobe::cli
