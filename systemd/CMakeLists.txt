# systemd integration: the unit (with this install's paths), the sysusers snippet, the udev rule
# for cameras and the example config, which becomes the live config on first install only.
set(SKYPROBED_PATH ${CMAKE_INSTALL_FULL_SBINDIR}/skyprobed)
set(SKYPROBE_CONFIG_FILE ${CMAKE_INSTALL_FULL_SYSCONFDIR}/skyprobe/skyprobed.json)
set(SKYPROBE_DOC_DIR ${CMAKE_INSTALL_FULL_DOCDIR})
configure_file(${PROJECT_SOURCE_DIR}/systemd/skyprobed.service.in ${PROJECT_BINARY_DIR}/systemd/skyprobed.service @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/systemd/skyprobed.service DESTINATION ${CMAKE_INSTALL_PREFIX}/lib/systemd/system)
install(FILES ${PROJECT_SOURCE_DIR}/systemd/skyprobe.sysusers.conf DESTINATION ${CMAKE_INSTALL_PREFIX}/lib/sysusers.d
  RENAME skyprobe.conf)
if(EXISTS ${PROJECT_SOURCE_DIR}/systemd/60-skyprobe-camera.rules)
  install(FILES ${PROJECT_SOURCE_DIR}/systemd/60-skyprobe-camera.rules DESTINATION ${CMAKE_INSTALL_PREFIX}/lib/udev/rules.d)
endif()
set(SKYPROBE_EXAMPLE_CONFIG ${PROJECT_SOURCE_DIR}/config/skyprobed.example.json)
install(FILES ${SKYPROBE_EXAMPLE_CONFIG} DESTINATION ${CMAKE_INSTALL_DOCDIR} OPTIONAL)
install(FILES ${SKYPROBE_EXAMPLE_CONFIG} DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/skyprobe OPTIONAL)
install(CODE "
  set(live \"\$ENV{DESTDIR}${SKYPROBE_CONFIG_FILE}\")
  if(NOT EXISTS \"\${live}\" AND EXISTS \"${SKYPROBE_EXAMPLE_CONFIG}\")
    message(STATUS \"Installing: \${live} (from the example config)\")
    file(COPY_FILE \"${SKYPROBE_EXAMPLE_CONFIG}\" \"\${live}\")
  endif()")
