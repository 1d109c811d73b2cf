# skyprobe: the command-line tool, one cmd_*.cpp per subcommand. It does not link OpenImageIO:
# on Debian that library pulls in hundreds more shared libraries, loaded at every start.
# --as-needed drops libraries the static libraries name but the CLI never calls. `skyprobe backfill`
# uses skyprobe_storage's catalog and EXR rewrite, not its previews: libfmt comes before it
# in the list, so the symbols fmt's headers emit in every object (its vtables) resolve to the shared
# library and the linker never takes the preview encoder's object for them, and OpenImageIO with it.
file(GLOB SKYPROBE_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(skyprobe ${SKYPROBE_CLI_SOURCES})
target_include_directories(skyprobe PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(skyprobe PRIVATE skyprobe_bench skyprobe_products skyprobe_hdr skyprobe_config skyprobe_capture_emulator
  skyprobe_capture_gphoto2 skyprobe_capture_sim fmt skyprobe_storage skyprobe_capture_strategies skyprobe_capture skyprobe_base skyprobe_version
  skyprobe_warnings
  ${CMAKE_DL_LIBS})
target_link_options(skyprobe PRIVATE LINKER:--as-needed)
set_target_properties(skyprobe PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${SKYPROBE_PROGRAM_DIR})
add_dependencies(skyprobe skyprobe_plot)
install(TARGETS skyprobe RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
