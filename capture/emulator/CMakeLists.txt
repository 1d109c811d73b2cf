# The PTP/IP camera emulator: a library so the gphoto2 tests run it in-process and the CLI's
# `skyprobe emulate-camera` runs it standalone.
add_library(skyprobe_ptpip_emulator STATIC ptpip_emulator.cpp ptpip_wire.cpp)
target_include_directories(skyprobe_ptpip_emulator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(skyprobe_ptpip_emulator PUBLIC skyprobe_capture spdlog::spdlog Threads::Threads
  PRIVATE skyprobe_warnings)

