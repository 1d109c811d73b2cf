cmake_minimum_required(VERSION 3.25)
project(skyprobe VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(SKYPROBE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(SKYPROBE_BUILD_TESTS "Build the test suite" ON)
option(SKYPROBE_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(SKYPROBE_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; ASan + UBSan)" OFF)

include(GNUInstallDirs)
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(TIFF REQUIRED)
# OpenImageIO's CMake package on Debian 12 names /usr/include/opencv4, so use pkg-config.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
pkg_check_modules(OPENEXR REQUIRED IMPORTED_TARGET OpenEXR)
pkg_check_modules(LIBRAW REQUIRED IMPORTED_TARGET libraw_r)
pkg_check_modules(GPHOTO2 REQUIRED IMPORTED_TARGET libgphoto2)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
pkg_check_modules(ERFA REQUIRED IMPORTED_TARGET erfa)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
# cpp-httplib ships a header and a shared library, but no CMake package.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(MOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)

# Our own code is held to -Wall -Wextra -Werror; third-party headers come in as SYSTEM.
add_library(skyprobe_warnings INTERFACE)
target_compile_options(skyprobe_warnings INTERFACE -Wall -Wextra -Werror -Wno-error=deprecated-declarations
  # GCC 12 reports false -Wrestrict/-Wstringop-overflow inside libstdc++'s std::string at -O3
  # (GCC bug 105329); keep them visible as warnings, not build breakers.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-error=restrict>
  $<$<CXX_COMPILER_ID:GNU>:-Wno-error=stringop-overflow>)

# Portable baseline: no host-specific -march flag (the roof PC is another CPU); SIMD kernels are
# dispatched at run time (hdr/src/merge_kernels.cpp, capture/strategies/src/strategy_analysis.cpp).
if(SKYPROBE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Fuzzing: every library is built with libFuzzer's coverage and the sanitizers, so the targets of
# tests/fuzz explore the parsers' own branches and stop at the first memory or UB error.
if(SKYPROBE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SKYPROBE_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(SkyprobeLibrary)

# skyprobe/version.hpp: the version and the git revision the programs were built from, for
# `--version` and the bench's report. Regenerated at every build, rewritten only when it changes.
set(SKYPROBE_VERSION_HEADER ${PROJECT_BINARY_DIR}/generated/skyprobe/version.hpp)
add_custom_target(skyprobe_version_header
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${SKYPROBE_VERSION_HEADER}
    -DVERSION=${PROJECT_VERSION} -P ${PROJECT_SOURCE_DIR}/cmake/version.cmake
  BYPRODUCTS ${SKYPROBE_VERSION_HEADER}
  COMMENT "skyprobe/version.hpp")
add_library(skyprobe_version INTERFACE)
target_include_directories(skyprobe_version INTERFACE ${PROJECT_BINARY_DIR}/generated)
add_dependencies(skyprobe_version skyprobe_version_header)

# The programs and the plot module they load sit together in bin/ of the build tree.
set(SKYPROBE_PROGRAM_DIR ${PROJECT_BINARY_DIR}/bin)

# Libraries in dependency order (docs/architecture.md; tools/check_includes.py keeps the order).
add_subdirectory(base)
add_subdirectory(capture)
add_subdirectory(config)
add_subdirectory(hdr)
add_subdirectory(products)
add_subdirectory(storage)
add_subdirectory(daemon)
add_subdirectory(bench/harness)
# The programs.
add_subdirectory(skyprobed)
add_subdirectory(cli)
add_subdirectory(systemd)

if(SKYPROBE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(SKYPROBE_BUILD_BENCH)
  add_subdirectory(bench/micro)
endif()

if(SKYPROBE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
