find_package(GTest REQUIRED)
include(GoogleTest)

# One GoogleTest executable per area; each test file lives in tests/<area>/.
# The PTP/IP camera emulator (tests/emulator) is built from the top level: the CLI's
# `emulate-camera` runs it standalone even when the tests are not built.

# Which areas to build: the sanitizer build in CI takes the unit-test areas only.
set(SKYPROBE_TEST_AREAS "config;capture;hdr;storage;daemon;gphoto2;tools;reliability" CACHE STRING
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

skyprobe_test_area(config skyprobe_config)
skyprobe_test_area(capture skyprobe_capture PkgConfig::OIIO)
skyprobe_test_area(hdr skyprobe_hdr PkgConfig::OIIO PkgConfig::OPENEXR)
skyprobe_test_area(storage skyprobe_storage SQLite::SQLite3 PkgConfig::OIIO)
skyprobe_test_area(daemon skyprobe_daemon_core PkgConfig::HTTPLIB PkgConfig::OIIO)
if(TARGET test_daemon)
  # The process tests run skyprobed; the install test installs it and the CLI.
  add_dependencies(test_daemon skyprobed skyprobe)
endif()
if(TARGET skyprobe_ptpip_emulator)
  skyprobe_test_area(gphoto2 skyprobe_capture skyprobe_hdr skyprobe_config skyprobe_ptpip_emulator PkgConfig::GPHOTO2
    PkgConfig::HTTPLIB)
  if(TARGET test_gphoto2 AND TARGET skyprobed)
    add_dependencies(test_gphoto2 skyprobed)  # the end-to-end test runs the daemon binary
  endif()
endif()
# Faults and attacks on the real daemon, CI-sized (bench/reliability.sh runs them long).
skyprobe_test_area(reliability skyprobe_daemon_core PkgConfig::HTTPLIB)
if(TARGET test_reliability)
  # The I/O fault tests run skyprobed with this library preloaded (ENOSPC/EIO at the syscall).
  add_library(skyprobe_io_fault_shim MODULE ${CMAKE_CURRENT_SOURCE_DIR}/reliability/shim/io_fault_shim.cpp)
  target_link_libraries(skyprobe_io_fault_shim PRIVATE ${CMAKE_DL_LIBS} skyprobe_warnings)
  add_dependencies(test_reliability skyprobed skyprobe_io_fault_shim)
  target_compile_definitions(test_reliability PRIVATE
    SKYPROBE_IO_FAULT_SHIM="$<TARGET_FILE:skyprobe_io_fault_shim>")
endif()
skyprobe_test_area(tools skyprobe_capture skyprobe_hdr skyprobe_ptpip_emulator PkgConfig::OIIO)
if(TARGET test_tools)
  # The bench's scoring is unit-tested in-process; the bench test runs the CLI binary itself.
  target_sources(test_tools PRIVATE ${PROJECT_SOURCE_DIR}/tools/skyprobe/bench_metrics.cpp)
  target_include_directories(test_tools PRIVATE ${PROJECT_SOURCE_DIR}/tools)
  add_dependencies(test_tools skyprobe)
endif()
