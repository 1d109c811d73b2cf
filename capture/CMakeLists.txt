# The camera interface, raw frames and their files, calibration, the ephemeris and the exposure
# strategies; the simulated camera, the libgphoto2 backend and the PTP/IP camera emulator are
# targets of their own in the subfolders.
skyprobe_library(capture)
target_link_libraries(skyprobe_capture PUBLIC skyprobe_base nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads
  PRIVATE PkgConfig::ERFA PkgConfig::LIBRAW TIFF::TIFF)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  set_source_files_properties(src/strategy_analysis.cpp PROPERTIES COMPILE_OPTIONS "-O2")
endif()

add_subdirectory(sim)
add_subdirectory(gphoto2)
add_subdirectory(emulator)
