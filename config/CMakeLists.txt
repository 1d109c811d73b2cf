# The daemon's JSON config: schema, validation, overrides from the command line.
skyprobe_library(config)
target_link_libraries(skyprobe_config PUBLIC skyprobe_capture_strategies skyprobe_capture skyprobe_base nlohmann_json::nlohmann_json)
