#include "skyprobe/config/config.hpp"

namespace skyprobe {

ConfigError::ConfigError(std::string source, std::vector<ConfigProblem> problems)
    : std::runtime_error([&] {
          std::string message;
          for (const auto& p : problems) {
              if (!message.empty()) message += "\n";
              message +=
                  source + ": " + (p.key_path.empty() ? std::string("(document)") : p.key_path) + ": " + p.message;
          }
          return message;
      }()),
      source_(std::move(source)),
      problems_(std::move(problems)) {}

std::vector<std::string> ConfigError::lines() const {
    std::vector<std::string> out;
    for (const auto& p : problems_)
        out.push_back((p.key_path.empty() ? std::string("(document)") : p.key_path) + ": " + p.message);
    return out;
}

}  // namespace skyprobe
