# rigdrive_daemon_core: rigdrived's RT loop, state machine, config, persistence and
# status JSON, as a library so that tests drive them directly (no sockets, no systemd).
# rigdrived: the daemon (non-RT thread: status socket, logging, sd_notify, persistence).
add_library(rigdrive_daemon_core STATIC
  src/canopen_nodes.cpp
  src/cli_args.cpp
  src/config.cpp
  src/persistence.cpp
  src/plausibility.cpp
  src/record.cpp
  src/rt_loop.cpp
  src/rt_loop_config.cpp
  src/rt_settings.cpp
  src/safety.cpp
  src/sd_notify.cpp
  src/sdo_service.cpp
  src/status_json.cpp
  src/timing.cpp)
add_library(rigdrive::daemon_core ALIAS rigdrive_daemon_core)
target_include_directories(rigdrive_daemon_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_daemon_core
  PUBLIC rigdrive_hal rigdrive_hal_json rigdrive_control rigdrive::estimator rigdrive::status nlohmann_json::nlohmann_json
    Threads::Threads
  PRIVATE rigdrive_common
  PRIVATE rigdrive_flags)

# rigdrived links the plant only for the embedded simulator bus (--bus sim, app/embedded_bus.cpp).
add_executable(rigdrived app/main.cpp app/daemon.cpp app/daemon_bus.cpp app/daemon_log.cpp
  app/embedded_bus.cpp app/persist.cpp app/startup.cpp)
target_link_libraries(rigdrived PRIVATE rigdrive_daemon_core rigdrive_status rigdrive::bus_sim
  spdlog::spdlog rigdrive_flags)
install(TARGETS rigdrived RUNTIME DESTINATION sbin)
# The example configuration is installed by systemd/CMakeLists.txt (never over an existing one).
