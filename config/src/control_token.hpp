// What makes a control token usable, shared by the config's check of http.control_token and
// the reader of http.control_token_file. Internal to the config.
#pragma once

#include <cstddef>
#include <string>

namespace skyprobe {

// Shorter tokens are guessable.
inline constexpr std::size_t kMinControlTokenLength = 16;
// At least kMinControlTokenLength printable characters, without spaces.
bool is_usable_control_token(const std::string& token);

}  // namespace skyprobe
