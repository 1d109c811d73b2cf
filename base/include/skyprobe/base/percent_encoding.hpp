// Percent-encoding (RFC 3986 section 2.1) for the two places skyprobe writes text that must not
// carry some bytes as themselves: the DNG description's key=value words (raw_io) and the daemon's
// URL query values.
#pragma once

#include <string>
#include <string_view>

namespace skyprobe {

// Replaces every byte of `text` that `keep` rejects by '%' and two upper-case hex digits. The set
// of bytes kept as themselves is the caller's: a URL query keeps only the unreserved characters,
// the DNG description every printable ASCII byte except its own separators.
std::string percent_encode(std::string_view text, bool (*keep)(unsigned char byte));

// Decodes every '%' followed by two hex digits (of either case); any other '%' is kept as it is.
std::string percent_decode(std::string_view text);

}  // namespace skyprobe
