# Unit tests of rigdrived's core (no real bus: the loop runs over in-process buses).
rigdrive_add_gtest(NAME test_daemon_config SOURCES test_config.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_config_loader SOURCES test_config_loader.cpp
  LIBS rigdrive_daemon_core rigdrive_common)
rigdrive_add_gtest(NAME test_daemon_lockfree SOURCES test_lockfree.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_timing SOURCES test_timing.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_safety SOURCES test_safety.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_plausibility SOURCES test_plausibility.cpp
  LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_persistence SOURCES test_persistence.cpp
  LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_persistence_faults SOURCES test_persistence_faults.cpp
  LIBS rigdrive_daemon_core TIMEOUT 120)
target_compile_definitions(test_daemon_config PRIVATE
  RIGDRIVE_EXAMPLE_CONFIG="${PROJECT_SOURCE_DIR}/config/rigdrive.json")
rigdrive_add_gtest(NAME test_daemon_rt_loop SOURCES test_rt_loop.cpp
  LIBS rigdrive_daemon_core rigdrive_test_support)
rigdrive_add_gtest(NAME test_daemon_rt_settings SOURCES test_rt_settings.cpp
  LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_record SOURCES test_record.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_sd_notify SOURCES test_sd_notify.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_daemon_bit_speed SOURCES test_bit_speed_stats.cpp
  LIBS rigdrive_daemon_core rigdrive_test_support)
rigdrive_add_gtest(NAME test_daemon_rt_header SOURCES test_rt_header.cpp LIBS rigdrive_daemon_core)
rigdrive_add_gtest(NAME test_rigdrived_cli SOURCES test_rigdrived_cli.cpp LIBS nlohmann_json::nlohmann_json)
target_compile_definitions(test_rigdrived_cli PRIVATE RIGDRIVED_BIN="$<TARGET_FILE:rigdrived>"
  RIGDRIVE_EXAMPLE_CONFIG="${PROJECT_SOURCE_DIR}/config/rigdrive.json")
add_dependencies(test_rigdrived_cli rigdrived)
rigdrive_add_gtest(NAME test_daemon_estimator_truth SOURCES test_estimator_truth.cpp
  LIBS rigdrive_daemon_core rigdrive::plant)
# The RT loop over the embedded simulator bus (links the plant: tests may; the core library may not).
rigdrive_add_gtest(NAME test_daemon_rt_loop_embedded
  SOURCES test_rt_loop_embedded.cpp ${PROJECT_SOURCE_DIR}/daemon/core/app/embedded_bus.cpp
  LIBS rigdrive_daemon_core rigdrive::bus_sim rigdrive_test_support TIMEOUT 120 SERIAL)
target_include_directories(test_daemon_rt_loop_embedded PRIVATE ${PROJECT_SOURCE_DIR}/daemon/core/app)
# Commissioning by SDO through the running loop's relay, against the simulator's CANopen slaves.
rigdrive_add_gtest(NAME test_daemon_sdo_service
  SOURCES test_sdo_service.cpp ${PROJECT_SOURCE_DIR}/daemon/core/app/embedded_bus.cpp
  LIBS rigdrive_daemon_core rigdrive::bus_sim rigdrive_test_support TIMEOUT 120)
target_include_directories(test_daemon_sdo_service PRIVATE ${PROJECT_SOURCE_DIR}/daemon/core/app)
target_compile_definitions(test_daemon_sdo_service PRIVATE
  RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds")
