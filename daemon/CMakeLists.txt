# The daemon's parts (scheduler, capture loop and its service state, archive writer, HTTP API,
# dashboard, MQTT, metrics, systemd integration) as a library, so tests run them in-process;
# skyprobed/ wires them.
skyprobe_library(daemon)
target_link_libraries(skyprobe_daemon PUBLIC skyprobe_storage skyprobe_products skyprobe_hdr skyprobe_config
  skyprobe_capture_sim skyprobe_capture_gphoto2 skyprobe_capture_strategies skyprobe_capture skyprobe_base
  PRIVATE PkgConfig::HTTPLIB PkgConfig::SYSTEMD PkgConfig::OIIO PkgConfig::MOSQUITTO)

# The dashboard (web/) is compiled in: GET / works with no files beside the binary.
set(SKYPROBE_WEB_FILES index.html app.css app.js)
list(TRANSFORM SKYPROBE_WEB_FILES PREPEND ${PROJECT_SOURCE_DIR}/web/ OUTPUT_VARIABLE SKYPROBE_WEB_PATHS)
set(SKYPROBE_WEB_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
add_custom_command(OUTPUT ${SKYPROBE_WEB_SOURCE}
  COMMAND ${CMAKE_COMMAND} -DWEB_DIR=${PROJECT_SOURCE_DIR}/web -DOUTPUT=${SKYPROBE_WEB_SOURCE}
    "-DFILES=${SKYPROBE_WEB_FILES}" -P ${PROJECT_SOURCE_DIR}/cmake/EmbedWebAssets.cmake
  DEPENDS ${SKYPROBE_WEB_PATHS} ${PROJECT_SOURCE_DIR}/cmake/EmbedWebAssets.cmake
  COMMENT "Embedding the dashboard (web/)" VERBATIM)
target_sources(skyprobe_daemon PRIVATE ${SKYPROBE_WEB_SOURCE})
