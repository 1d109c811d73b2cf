# skyprobed: the observatory daemon. Its main only wires the config, the service and the signals.
add_executable(skyprobed main.cpp)
target_link_libraries(skyprobed PRIVATE skyprobe_daemon skyprobe_version skyprobe_warnings)
set_target_properties(skyprobed PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${SKYPROBE_PROGRAM_DIR})
install(TARGETS skyprobed RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
