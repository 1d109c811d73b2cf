# libFuzzer targets for the parsers that read what a user or a camera hands the daemon (built with
# -DSKYPROBE_FUZZ=ON and clang; tools/dev.sh fuzz builds and runs them, tests/fuzz/run.sh runs them
# for a bounded time each). Every library of this build is instrumented (top-level CMakeLists.txt).
function(skyprobe_fuzz_target name)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN} skyprobe_warnings)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  list(APPEND SKYPROBE_FUZZ_TARGETS fuzz_${name})
  set(SKYPROBE_FUZZ_TARGETS ${SKYPROBE_FUZZ_TARGETS} PARENT_SCOPE)
endfunction()

skyprobe_fuzz_target(config skyprobe_config)
skyprobe_fuzz_target(calibration skyprobe_capture)
skyprobe_fuzz_target(tzif skyprobe_base)
skyprobe_fuzz_target(posix_tz_rule skyprobe_base)
skyprobe_fuzz_target(ptpip skyprobe_capture_emulator)
skyprobe_fuzz_target(gphoto2_choices skyprobe_capture_gphoto2 PkgConfig::GPHOTO2)
skyprobe_fuzz_target(http_range skyprobe_daemon)
skyprobe_fuzz_target(http_query skyprobe_daemon PkgConfig::HTTPLIB)
# http_support.hpp is the daemon's internal header for what every route shares.
target_include_directories(fuzz_http_query PRIVATE ${PROJECT_SOURCE_DIR}/daemon/src)

# The seed corpora, written by the project's own writers (run.sh calls it).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE skyprobe_config skyprobe_capture_sim skyprobe_capture_emulator
  skyprobe_warnings)

add_custom_target(fuzz DEPENDS ${SKYPROBE_FUZZ_TARGETS} fuzz_make_seeds)
