# The bench harness behind `skyprobe bench`: scenes, the capture-and-merge run, scoring against
# the simulator's truth, reports and the simulated day; and the plot module it loads.
skyprobe_library(bench)
target_link_libraries(skyprobe_bench PUBLIC skyprobe_products skyprobe_hdr skyprobe_capture_sim skyprobe_capture_strategies skyprobe_capture
  skyprobe_base
  PRIVATE skyprobe_version ${CMAKE_DL_LIBS})
# The report names the build it ran on.
string(TOUPPER "${CMAKE_BUILD_TYPE}" SKYPROBE_BUILD_TYPE_UPPER)
set_source_files_properties(src/machine.cpp PROPERTIES COMPILE_DEFINITIONS
  "SKYPROBE_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\";SKYPROBE_CXX_FLAGS=\"${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${SKYPROBE_BUILD_TYPE_UPPER}}\"")
# `skyprobe bench --score` decodes HDRMerge's Deflate-compressed float DNG itself.
find_package(ZLIB REQUIRED)
target_link_libraries(skyprobe_bench PRIVATE ZLIB::ZLIB)

# `skyprobe bench --out` draws its plot with OpenImageIO in a module it dlopens only then
# (skyprobe/bench/plot_module.h). Built next to the programs; installed in <libdir>/skyprobe, which the CLI
# finds relative to its own location (a relocatable install).
add_library(skyprobe_plot MODULE plot/time_error_plot.cpp)
target_include_directories(skyprobe_plot PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skyprobe_plot PRIVATE PkgConfig::OIIO skyprobe_warnings)
set_target_properties(skyprobe_plot PROPERTIES PREFIX "lib" OUTPUT_NAME skyprobe_plot
  LIBRARY_OUTPUT_DIRECTORY ${SKYPROBE_PROGRAM_DIR} CXX_VISIBILITY_PRESET hidden)
install(TARGETS skyprobe_plot LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/skyprobe)
file(RELATIVE_PATH SKYPROBE_PLOT_MODULE_INSTALL_RELDIR ${CMAKE_INSTALL_FULL_BINDIR}
  ${CMAKE_INSTALL_FULL_LIBDIR}/skyprobe)
set_source_files_properties(src/plot.cpp PROPERTIES COMPILE_DEFINITIONS
  "SKYPROBE_PLOT_MODULE_INSTALL_RELDIR=\"${SKYPROBE_PLOT_MODULE_INSTALL_RELDIR}\"")
