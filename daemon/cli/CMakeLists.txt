# rigdrive: the operator CLI (status, watch, config, arm, disarm, reset, save).
include(GNUInstallDirs)
add_executable(rigdrive main.cpp)
# rigdrive_daemon_core for `rigdrive dbc`: the daemon's own config loader and PDO plan.
target_link_libraries(rigdrive PRIVATE rigdrive::status rigdrive::common rigdrive::rig rigdrive_hal_json
  rigdrive_daemon_core rigdrive_flags)
install(TARGETS rigdrive RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
