# Writes a C++ source holding the dashboard's files (web/) as byte arrays, run at build time:
#   cmake -DWEB_DIR=... -DOUTPUT=... -DFILES="index.html;app.js;..." -P EmbedWebAssets.cmake
# Each file becomes one WebAsset (daemon/include/skyprobe/daemon/web_assets.hpp) with its
# content type and a strong ETag (the first 16 hex digits of its SHA-256).
set(body "")
set(table "")
set(index 0)
foreach(name IN LISTS FILES)
  set(path "${WEB_DIR}/${name}")
  file(READ "${path}" hex HEX)
  file(SHA256 "${path}" sha)
  string(SUBSTRING "${sha}" 0 16 etag)
  string(LENGTH "${hex}" hex_length)
  math(EXPR size "${hex_length} / 2")
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," bytes "${hex}")
  string(REGEX REPLACE "(0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,0x..,)" "\\1\n" bytes "${bytes}")
  if(name MATCHES "\\.html$")
    set(type "text/html; charset=utf-8")
  elseif(name MATCHES "\\.js$")
    set(type "text/javascript; charset=utf-8")
  elseif(name MATCHES "\\.css$")
    set(type "text/css; charset=utf-8")
  elseif(name MATCHES "\\.svg$")
    set(type "image/svg+xml")
  else()
    message(FATAL_ERROR "EmbedWebAssets: no content type for ${name}")
  endif()
  string(APPEND body "const unsigned char kAsset${index}[] = {\n${bytes}};\n")
  string(APPEND table "    {\"${name}\", \"${type}\", \"\\\"${etag}\\\"\", {reinterpret_cast<const char*>(kAsset${index}), ${size}}},\n")
  math(EXPR index "${index} + 1")
endforeach()
file(WRITE "${OUTPUT}.tmp" "// Generated from web/ by cmake/EmbedWebAssets.cmake; do not edit.
#include \"skyprobe/daemon/web_assets.hpp\"

namespace skyprobe::daemon {

namespace {
${body}
const WebAsset kAssets[] = {
${table}};
}  // namespace

std::span<const WebAsset> web_assets() { return kAssets; }

}  // namespace skyprobe::daemon
")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
file(REMOVE "${OUTPUT}.tmp")
