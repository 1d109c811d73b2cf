skyprobe_library(products)
target_link_libraries(skyprobe_products PUBLIC skyprobe_hdr skyprobe_capture_sim skyprobe_capture skyprobe_base nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::OPENEXR spdlog::spdlog)
