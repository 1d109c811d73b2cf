find_package(GTest REQUIRED)
include(GoogleTest)

# One GoogleTest executable per area; each test file lives in tests/<area>/.

# Which areas to build: the sanitizer build in CI takes the unit-test areas only.
set(SKYPROBE_TEST_AREAS "base;config;capture;hdr;products;storage;daemon;gphoto2;bench;cli;reliability" CACHE STRING
  "test areas to build")

function(skyprobe_test_area area)
  if(NOT area IN_LIST SKYPROBE_TEST_AREAS)
    return()
  endif()
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(test_${area} ${sources})
  target_include_directories(test_${area} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(test_${area} PRIVATE ${ARGN} skyprobe_warnings GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(test_${area} PRIVATE
    SKYPROBE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SKYPROBE_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(test_${area} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${area})
endfunction()

skyprobe_test_area(base skyprobe_base PkgConfig::OPENEXR PkgConfig::OIIO)
skyprobe_test_area(config skyprobe_config)
skyprobe_test_area(capture skyprobe_capture_sim skyprobe_capture_strategies skyprobe_capture PkgConfig::OIIO)
skyprobe_test_area(hdr skyprobe_hdr skyprobe_capture_sim PkgConfig::OIIO PkgConfig::OPENEXR)
skyprobe_test_area(products skyprobe_bench skyprobe_products skyprobe_hdr skyprobe_capture_sim skyprobe_capture PkgConfig::OPENEXR)
skyprobe_test_area(storage skyprobe_storage skyprobe_capture_sim SQLite::SQLite3 PkgConfig::OIIO)
skyprobe_test_area(daemon skyprobe_daemon skyprobe_bench PkgConfig::HTTPLIB PkgConfig::OIIO PkgConfig::MOSQUITTO)
if(TARGET test_daemon)
  # The process tests run skyprobed; the install test installs it and the CLI.
  add_dependencies(test_daemon skyprobed skyprobe)
endif()
skyprobe_test_area(gphoto2 skyprobe_capture_gphoto2 skyprobe_capture_emulator skyprobe_hdr skyprobe_config skyprobe_storage
  PkgConfig::GPHOTO2 PkgConfig::HTTPLIB)
if(TARGET test_gphoto2)
  add_dependencies(test_gphoto2 skyprobed)  # the end-to-end test runs the daemon binary
endif()
# The bench harness is tested in-process and through the CLI binary, which the tests run.
skyprobe_test_area(bench skyprobe_bench skyprobe_capture_sim PkgConfig::OIIO)
if(TARGET test_bench)
  add_dependencies(test_bench skyprobe)
endif()
skyprobe_test_area(cli skyprobe_storage skyprobe_bench skyprobe_capture_emulator skyprobe_capture_sim skyprobe_hdr PkgConfig::OIIO)
if(TARGET test_cli)
  add_dependencies(test_cli skyprobe)
endif()
# Faults and attacks on the real daemon, CI-sized (bench/reliability.sh runs them long).
skyprobe_test_area(reliability skyprobe_daemon PkgConfig::HTTPLIB)
if(TARGET test_reliability)
  # The I/O fault tests run skyprobed with this library preloaded (ENOSPC/EIO at the syscall).
  add_library(skyprobe_io_fault_shim MODULE ${CMAKE_CURRENT_SOURCE_DIR}/reliability/shim/io_fault_shim.cpp)
  target_link_libraries(skyprobe_io_fault_shim PRIVATE ${CMAKE_DL_LIBS} skyprobe_warnings)
  add_dependencies(test_reliability skyprobed skyprobe_io_fault_shim)
  target_compile_definitions(test_reliability PRIVATE
    SKYPROBE_IO_FAULT_SHIM="$<TARGET_FILE:skyprobe_io_fault_shim>")
endif()

if(TARGET test_products)
  # The sky pass's two kernels are compared directly (products/src/sky_pass_kernel.hpp).
  target_include_directories(test_products PRIVATE ${PROJECT_SOURCE_DIR}/products/src)
endif()
