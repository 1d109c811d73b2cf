# systemd integration: the unit, the sysusers snippet, the udev rule for cameras and the example
# config, which becomes the live config on first install only.
#
# Everything lands under the prefix given at install time (`cmake --install build --prefix P`,
# default CMAKE_INSTALL_PREFIX), so the unit is generated at install time with that prefix's
# paths: P/sbin/skyprobed, P/etc/skyprobe/skyprobed.json (/etc/skyprobe for the prefix /usr, as
# GNUInstallDirs does), P/lib/systemd/system, P/lib/sysusers.d, P/lib/udev/rules.d — directories
# systemd, systemd-sysusers and udev all read for /usr and /usr/local.
install(FILES ${PROJECT_SOURCE_DIR}/systemd/skyprobe.sysusers.conf DESTINATION lib/sysusers.d RENAME skyprobe.conf)
install(FILES ${PROJECT_SOURCE_DIR}/systemd/60-skyprobe-camera.rules DESTINATION lib/udev/rules.d)
set(SKYPROBE_EXAMPLE_CONFIG ${PROJECT_SOURCE_DIR}/config/skyprobed.example.json)
install(FILES ${SKYPROBE_EXAMPLE_CONFIG} DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(CODE "
  set(prefix \"\${CMAKE_INSTALL_PREFIX}\")
  # A directory from GNUInstallDirs, made absolute under the prefix being installed to.
  function(skyprobe_install_dir out relative)
    if(IS_ABSOLUTE \"\${relative}\")
      set(\${out} \"\${relative}\" PARENT_SCOPE)
    else()
      set(\${out} \"\${prefix}/\${relative}\" PARENT_SCOPE)
    endif()
  endfunction()
  skyprobe_install_dir(sbindir \"${CMAKE_INSTALL_SBINDIR}\")
  skyprobe_install_dir(docdir \"${CMAKE_INSTALL_DOCDIR}\")
  if(prefix STREQUAL \"/usr\" AND NOT IS_ABSOLUTE \"${CMAKE_INSTALL_SYSCONFDIR}\")
    set(sysconfdir \"/etc\")
  else()
    skyprobe_install_dir(sysconfdir \"${CMAKE_INSTALL_SYSCONFDIR}\")
  endif()
  set(SKYPROBED_PATH \"\${sbindir}/skyprobed\")
  set(SKYPROBE_CONFIG_FILE \"\${sysconfdir}/skyprobe/skyprobed.json\")
  set(SKYPROBE_DOC_DIR \"\${docdir}\")
  set(unit \"${PROJECT_BINARY_DIR}/systemd/install/skyprobed.service\")
  configure_file(\"${PROJECT_SOURCE_DIR}/systemd/skyprobed.service.in\" \"\${unit}\" @ONLY)
  file(INSTALL DESTINATION \"\${prefix}/lib/systemd/system\" TYPE FILE FILES \"\${unit}\")
  file(INSTALL DESTINATION \"\${sysconfdir}/skyprobe\" TYPE FILE FILES \"${SKYPROBE_EXAMPLE_CONFIG}\")
  # The live config: a copy of the example on first install, never overwritten afterwards.
  set(live \"\$ENV{DESTDIR}\${SKYPROBE_CONFIG_FILE}\")
  if(NOT EXISTS \"\${live}\")
    message(STATUS \"Installing: \${live} (from the example config)\")
    file(COPY_FILE \"${SKYPROBE_EXAMPLE_CONFIG}\" \"\${live}\")
  else()
    message(STATUS \"Keeping: \${live} (the live config is never overwritten)\")
  endif()")
