skyprobe_library(capture)
target_link_libraries(skyprobe_capture PUBLIC nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads
  PRIVATE PkgConfig::ERFA PkgConfig::LIBRAW TIFF::TIFF PkgConfig::OPENEXR PkgConfig::GPHOTO2 PkgConfig::LIBUSB)
# At -O3, GCC 12.2 gives wrong saturated/underexposed counts in the frame-analysis loops (a
# multiple of 65535 a pixel: AnalyzeFrame.FastPathAgreesWithTheReference and
# AnalyzeFrame.LoneDefects... fail in Release only; -O2 and the sanitizer build agree with the
# reference). The kernels are written to vectorise at -O2, so this file is held there.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  set_source_files_properties(src/strategy_analysis.cpp PROPERTIES COMPILE_OPTIONS "-O2")
endif()
