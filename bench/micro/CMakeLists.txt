# Google Benchmark executables, one per *_bench.cpp. Performance targets live here, never in timed
# unit tests.
find_package(benchmark REQUIRED)
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE skyprobe_storage skyprobe_hdr skyprobe_capture_sim skyprobe_capture_strategies skyprobe_capture
    skyprobe_base skyprobe_warnings benchmark::benchmark)
endforeach()
target_link_libraries(gphoto2_bench PRIVATE skyprobe_capture_emulator skyprobe_capture_gphoto2)
foreach(name service_bench products_bench)
  target_link_libraries(${name} PRIVATE skyprobe_daemon PkgConfig::HTTPLIB)
endforeach()
target_link_libraries(merge_bench PRIVATE skyprobe_products)
