# The daemon's parts (scheduler, capture loop and its service state, archive writer, HTTP API,
# metrics, systemd integration) as a library, so tests run them in-process; skyprobed/ wires them.
skyprobe_library(daemon)
target_link_libraries(skyprobe_daemon PUBLIC skyprobe_storage skyprobe_hdr skyprobe_config skyprobe_capture_sim
  skyprobe_capture_gphoto2 skyprobe_capture skyprobe_base PRIVATE PkgConfig::HTTPLIB PkgConfig::SYSTEMD)
