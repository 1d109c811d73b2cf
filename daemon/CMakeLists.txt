# The daemon's parts (scheduler, HTTP API, service state) are a library so tests can run them
# in-process; skyprobed's main only wires them together.
file(GLOB SKYPROBE_DAEMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(SKYPROBE_DAEMON_SOURCES)
  # The dashboard (web/) is compiled in: GET / works with no files beside the binary.
  set(SKYPROBE_WEB_FILES index.html app.css app.js)
  list(TRANSFORM SKYPROBE_WEB_FILES PREPEND ${PROJECT_SOURCE_DIR}/web/ OUTPUT_VARIABLE SKYPROBE_WEB_PATHS)
  set(SKYPROBE_WEB_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
  add_custom_command(OUTPUT ${SKYPROBE_WEB_SOURCE}
    COMMAND ${CMAKE_COMMAND} -DWEB_DIR=${PROJECT_SOURCE_DIR}/web -DOUTPUT=${SKYPROBE_WEB_SOURCE}
      "-DFILES=${SKYPROBE_WEB_FILES}" -P ${PROJECT_SOURCE_DIR}/cmake/EmbedWebAssets.cmake
    DEPENDS ${SKYPROBE_WEB_PATHS} ${PROJECT_SOURCE_DIR}/cmake/EmbedWebAssets.cmake
    COMMENT "Embedding the dashboard (web/)" VERBATIM)
  add_library(skyprobe_daemon_core STATIC ${SKYPROBE_DAEMON_SOURCES} ${SKYPROBE_WEB_SOURCE})
  target_include_directories(skyprobe_daemon_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(skyprobe_daemon_core PUBLIC skyprobe_storage skyprobe_products skyprobe_hdr skyprobe_capture skyprobe_config
    PRIVATE skyprobe_warnings PkgConfig::HTTPLIB PkgConfig::SYSTEMD PkgConfig::OIIO PkgConfig::MOSQUITTO)
  # skyprobed parses its options with the CLI's strict shared parser (tools/skyprobe/options.*).
  add_executable(skyprobed main.cpp ${PROJECT_SOURCE_DIR}/tools/skyprobe/options.cpp)
  target_include_directories(skyprobed PRIVATE ${PROJECT_SOURCE_DIR}/tools)
  target_link_libraries(skyprobed PRIVATE skyprobe_daemon_core skyprobe_warnings)
  install(TARGETS skyprobed RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
endif()

# The command-line tool. It does not link OpenImageIO: on Debian that library pulls in ~220 more
# shared libraries and ~0.4 s of CPU at every start. --as-needed drops libraries the static
# libraries name but the CLI never calls (skyprobe_hdr lists OpenImageIO without using it).
file(GLOB SKYPROBE_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tools/skyprobe/*.cpp)
add_executable(skyprobe ${SKYPROBE_CLI_SOURCES})
target_include_directories(skyprobe PRIVATE ${PROJECT_SOURCE_DIR}/tools)
target_link_libraries(skyprobe PRIVATE skyprobe_products skyprobe_hdr skyprobe_capture skyprobe_config skyprobe_ptpip_emulator
  skyprobe_warnings ${CMAKE_DL_LIBS})
target_link_options(skyprobe PRIVATE LINKER:--as-needed)
install(TARGETS skyprobe RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# `skyprobe bench --out` draws its plot with OpenImageIO in a module it dlopens only then
# (tools/skyprobe/plot/plot_module.h). Built next to the executable; installed in
# <libdir>/skyprobe, which the CLI finds relative to its own location (a relocatable install).
add_library(skyprobe_plot MODULE ${PROJECT_SOURCE_DIR}/tools/skyprobe/plot/time_error_plot.cpp)
target_link_libraries(skyprobe_plot PRIVATE PkgConfig::OIIO skyprobe_warnings)
set_target_properties(skyprobe_plot PROPERTIES PREFIX "lib" OUTPUT_NAME skyprobe_plot
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} CXX_VISIBILITY_PRESET hidden)
add_dependencies(skyprobe skyprobe_plot)
install(TARGETS skyprobe_plot LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/skyprobe)
file(RELATIVE_PATH SKYPROBE_PLOT_MODULE_INSTALL_RELDIR ${CMAKE_INSTALL_FULL_BINDIR}
  ${CMAKE_INSTALL_FULL_LIBDIR}/skyprobe)
set_source_files_properties(${PROJECT_SOURCE_DIR}/tools/skyprobe/bench_plot.cpp PROPERTIES COMPILE_DEFINITIONS
  "SKYPROBE_PLOT_MODULE_INSTALL_RELDIR=\"${SKYPROBE_PLOT_MODULE_INSTALL_RELDIR}\"")

# `skyprobe bench` prints the build it ran on (the git revision is the one at configure time).
execute_process(COMMAND git -C ${PROJECT_SOURCE_DIR} describe --always --dirty
  OUTPUT_VARIABLE SKYPROBE_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
string(TOUPPER "${CMAKE_BUILD_TYPE}" SKYPROBE_BUILD_TYPE_UPPER)
set_source_files_properties(${PROJECT_SOURCE_DIR}/tools/skyprobe/bench_machine.cpp PROPERTIES COMPILE_DEFINITIONS
  "SKYPROBE_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\";SKYPROBE_CXX_FLAGS=\"${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${SKYPROBE_BUILD_TYPE_UPPER}}\";SKYPROBE_GIT_DESCRIBE=\"${SKYPROBE_GIT_DESCRIBE}\"")

# `skyprobe bench --score` decodes HDRMerge's Deflate-compressed float DNG itself.
find_package(ZLIB REQUIRED)
target_link_libraries(skyprobe PRIVATE ZLIB::ZLIB)

# The unit, sysusers snippet, udev rule and example config (systemd/CMakeLists.txt).
add_subdirectory(${PROJECT_SOURCE_DIR}/systemd ${PROJECT_BINARY_DIR}/systemd)
