// The dashboard's files (web/), embedded in the binary at build time (cmake/EmbedWebAssets.cmake),
// so skyprobed serves its page with no file, CDN or network beside itself.
#pragma once

#include <span>
#include <string_view>

namespace skyprobe::daemon {

struct WebAsset {
    std::string_view name;          // the file's name under web/, e.g. "app.js"
    std::string_view content_type;  // e.g. "text/javascript; charset=utf-8"
    std::string_view etag;          // a quoted strong ETag: the content's SHA-256, 16 hex digits
    std::string_view content;
};

std::span<const WebAsset> web_assets();

}  // namespace skyprobe::daemon
