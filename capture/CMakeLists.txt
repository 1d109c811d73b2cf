# The camera interface, raw frames and their files, calibration and the ephemeris; the exposure
# strategies, the simulated camera, the libgphoto2 backend and the PTP/IP camera emulator are
# targets of their own in the subfolders.
skyprobe_library(capture)
target_link_libraries(skyprobe_capture PUBLIC skyprobe_base nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads
  PRIVATE PkgConfig::ERFA PkgConfig::LIBRAW TIFF::TIFF)

add_subdirectory(strategies)
add_subdirectory(sim)
add_subdirectory(gphoto2)
add_subdirectory(emulator)
