# The PTP/IP camera emulator: a library so the gphoto2 tests run it in-process and the CLI's
# `skyprobe emulate-camera` runs it standalone.
add_library(skyprobe_ptpip_emulator STATIC ptpip_emulator.cpp ptpip_wire.cpp)
target_include_directories(skyprobe_ptpip_emulator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(skyprobe_ptpip_emulator PUBLIC skyprobe_capture spdlog::spdlog Threads::Threads
  PRIVATE skyprobe_warnings)

# The CLI is defined in daemon/, before tests/ is read, so it is linked to the emulator from here.
if(TARGET skyprobe)
  target_link_libraries(skyprobe PRIVATE skyprobe_ptpip_emulator)
  target_compile_definitions(skyprobe PRIVATE SKYPROBE_HAVE_EMULATOR=1)
endif()
