# The daemon's JSON config: schema, validation, overrides from the command line; camera.port is
# checked with the libgphoto2 backend's port grammar.
skyprobe_library(config)
target_link_libraries(skyprobe_config PUBLIC skyprobe_capture_gphoto2 skyprobe_capture_strategies skyprobe_capture skyprobe_base
  nlohmann_json::nlohmann_json)
