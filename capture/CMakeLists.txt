skyprobe_library(capture)
target_link_libraries(skyprobe_capture PUBLIC nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads
  PRIVATE PkgConfig::ERFA PkgConfig::LIBRAW TIFF::TIFF PkgConfig::OIIO PkgConfig::GPHOTO2 PkgConfig::LIBUSB)
