skyprobe_library(products)
target_link_libraries(skyprobe_products PUBLIC skyprobe_hdr skyprobe_capture nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::OPENEXR spdlog::spdlog)
