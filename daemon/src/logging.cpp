#include "skyprobe/daemon/logging.hpp"

#include <memory>
#include <stdexcept>

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace skyprobe::daemon {

namespace {

// The message with what could break its line escaped: as a JSON string body (%*: quotes,
// backslashes and control characters), or for text lines (%~: control characters as \xNN), so
// a client's bytes in a logged value (a decoded path with "%0a") cannot forge an entry.
class EscapedMessage final : public spdlog::custom_flag_formatter {
public:
    explicit EscapedMessage(bool json) : json_(json) {}
    void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
        static const char* hex = "0123456789abcdef";
        for (char c : std::string_view(msg.payload.data(), msg.payload.size())) {
            const auto u = static_cast<unsigned char>(c);
            if (json_ && (c == '"' || c == '\\')) {
                dest.push_back('\\');
                dest.push_back(c);
            } else if (json_ && u < 0x20) {
                const char esc[] = {'\\', 'u', '0', '0', hex[u >> 4], hex[u & 15]};
                dest.append(esc, esc + 6);
            } else if (!json_ && (u < 0x20 || u == 0x7f)) {
                const char esc[] = {'\\', 'x', hex[u >> 4], hex[u & 15]};
                dest.append(esc, esc + 4);
            } else {
                dest.push_back(c);
            }
        }
    }
    std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<EscapedMessage>(json_); }

private:
    bool json_;
};

}  // namespace

void configure_logging(const std::string& level, const std::string& format) {
    const auto lvl = spdlog::level::from_str(level);
    if (lvl == spdlog::level::off && level != "off") {
        throw std::invalid_argument("logging.level '" + level + "' is not one of trace|debug|info|warn|error|critical|off");
    }
    auto logger = spdlog::get("skyprobed");
    if (!logger) {
        logger = spdlog::stderr_color_mt("skyprobed");
        spdlog::set_default_logger(logger);
    }
    if (format == "json") {
        auto formatter = std::make_unique<spdlog::pattern_formatter>(spdlog::pattern_time_type::utc);
        formatter->add_flag<EscapedMessage>('*', true).set_pattern(
            R"({"time":"%Y-%m-%dT%H:%M:%S.%eZ","level":"%l","thread":%t,"msg":"%*"})");
        logger->set_formatter(std::move(formatter));
    } else if (format == "text") {
        auto formatter = std::make_unique<spdlog::pattern_formatter>(spdlog::pattern_time_type::utc);
        formatter->add_flag<EscapedMessage>('~', false).set_pattern("%Y-%m-%dT%H:%M:%S.%eZ %l %~");
        logger->set_formatter(std::move(formatter));
    } else {
        throw std::invalid_argument("logging.format '" + format + "' is not one of text|json");
    }
    logger->set_level(lvl);
    logger->flush_on(spdlog::level::info);
}

}  // namespace skyprobe::daemon
