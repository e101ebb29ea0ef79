# systemd integration: units, the vcan0 netdev for systemd-networkd, the control group
# (sysusers.d) and the install rules that put binaries, units and the example config in place.
# The unit files here name the packaged paths (/usr/sbin/rigdrived, /usr/bin/rigdrive-sim);
# at install time those are rewritten to the real prefix, so `cmake --install build --prefix
# /tmp/x` yields units whose ExecStart exists (checked by the systemd_units_verify test).
include(GNUInstallDirs)

# rigdrived installs itself (daemon/core: sbin); the simulator has no rule of its own.
if(TARGET rigdrive-sim)
  install(TARGETS rigdrive-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

set(RIGDRIVE_UNIT_DIR lib/systemd/system)
foreach(unit rigdrived.service rigdrive-sim.service)
  install(CODE "
    set(prefix \"\${CMAKE_INSTALL_PREFIX}\")
    file(READ \"${CMAKE_CURRENT_SOURCE_DIR}/${unit}\" text)
    string(REPLACE \"/usr/sbin/rigdrived\" \"\${prefix}/${CMAKE_INSTALL_SBINDIR}/rigdrived\" text \"\${text}\")
    string(REPLACE \"/usr/bin/rigdrive-sim\" \"\${prefix}/${CMAKE_INSTALL_BINDIR}/rigdrive-sim\" text \"\${text}\")
    set(dest \"\$ENV{DESTDIR}\${prefix}/${RIGDRIVE_UNIT_DIR}\")
    file(MAKE_DIRECTORY \"\${dest}\")
    message(STATUS \"Installing: \${dest}/${unit}\")
    file(WRITE \"\${dest}/${unit}\" \"\${text}\")
  ")
endforeach()
install(FILES 80-vcan0.netdev 80-vcan0.network DESTINATION lib/systemd/network)
install(FILES rigdrive.sysusers DESTINATION lib/sysusers.d RENAME rigdrive.conf)

# The example configuration (config/rigdrive.json; its only install rule): always as
# rigdrive.json.example, and as rigdrive.json only when none exists yet, so a reinstall never
# clobbers a tuned rig's file.
# Prefix /usr means /etc (FHS); any other prefix gets <prefix>/etc, decided at install time.
set(RIGDRIVE_EXAMPLE_CONFIG ${PROJECT_SOURCE_DIR}/config/rigdrive.json)
if(EXISTS ${RIGDRIVE_EXAMPLE_CONFIG})
  install(CODE "
    if(CMAKE_INSTALL_PREFIX STREQUAL \"/usr\")
      set(etc \"/etc\")
    else()
      set(etc \"\${CMAKE_INSTALL_PREFIX}/etc\")
    endif()
    set(dir \"\$ENV{DESTDIR}\${etc}/rigdrive\")
    file(MAKE_DIRECTORY \"\${dir}\")
    message(STATUS \"Installing: \${dir}/rigdrive.json.example\")
    file(COPY_FILE \"${RIGDRIVE_EXAMPLE_CONFIG}\" \"\${dir}/rigdrive.json.example\")
    if(NOT EXISTS \"\${dir}/rigdrive.json\")
      message(STATUS \"Installing: \${dir}/rigdrive.json\")
      file(COPY_FILE \"${RIGDRIVE_EXAMPLE_CONFIG}\" \"\${dir}/rigdrive.json\")
    else()
      message(STATUS \"Keeping existing: \${dir}/rigdrive.json\")
    endif()
    # The EDS files the example config names (bus.canopen.nodes.*.eds, relative to its dir).
    message(STATUS \"Installing: \${dir}/eds\")
    file(COPY \"${PROJECT_SOURCE_DIR}/config/eds\" DESTINATION \"\${dir}\")
  ")
endif()
