# Google Benchmark executables, one per bench/*_bench.cpp. Performance targets live here,
# never in timed unit tests.
find_package(benchmark REQUIRED)
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  # The gphoto2 bench runs the PTP/IP emulator, which is built with the tests.
  if(name STREQUAL "gphoto2_bench" AND NOT TARGET skyprobe_ptpip_emulator)
    continue()
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE skyprobe_hdr skyprobe_capture skyprobe_warnings benchmark::benchmark)
  if(TARGET skyprobe_storage)
    target_link_libraries(${name} PRIVATE skyprobe_storage)
  endif()
endforeach()
if(TARGET gphoto2_bench)
  target_link_libraries(gphoto2_bench PRIVATE skyprobe_ptpip_emulator)
endif()
