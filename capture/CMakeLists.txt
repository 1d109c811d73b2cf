file(GLOB_RECURSE SKYPROBE_CAPTURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(skyprobe_capture STATIC ${SKYPROBE_CAPTURE_SOURCES})
target_include_directories(skyprobe_capture PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skyprobe_capture PRIVATE skyprobe_warnings)
target_link_libraries(skyprobe_capture PUBLIC skyprobe_config nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads
  PRIVATE PkgConfig::ERFA PkgConfig::LIBRAW TIFF::TIFF PkgConfig::OIIO PkgConfig::GPHOTO2 PkgConfig::LIBUSB)
