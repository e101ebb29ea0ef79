rigdrive_add_gtest(NAME test_status_protocol SOURCES test_status_protocol.cpp
  LIBS rigdrive::status LABELS status TIMEOUT 60)
rigdrive_add_gtest(NAME test_status_server SOURCES test_status_server.cpp
  LIBS rigdrive::status Threads::Threads LABELS status TIMEOUT 120)
rigdrive_add_gtest(NAME test_status_cli SOURCES test_status_cli.cpp
  LIBS rigdrive::status Threads::Threads LABELS status TIMEOUT 120)
target_compile_definitions(test_status_cli PRIVATE RIGDRIVE_CLI_PATH="$<TARGET_FILE:rigdrive>")
add_dependencies(test_status_cli rigdrive)

# systemd units: hardening exposure of the unit files as shipped, and `systemd-analyze verify`
# of the units a real `cmake --install` produces (skipped until rigdrived/rigdrive-sim exist).
set(RIGDRIVE_CHECK_UNITS ${PROJECT_SOURCE_DIR}/systemd/check-units.sh)
add_test(NAME systemd_units_security
  COMMAND ${RIGDRIVE_CHECK_UNITS} security ${PROJECT_SOURCE_DIR}/systemd 2.5)
add_test(NAME systemd_units_verify COMMAND ${RIGDRIVE_CHECK_UNITS} verify ${CMAKE_BINARY_DIR})
set_tests_properties(systemd_units_security systemd_units_verify PROPERTIES
  LABELS status TIMEOUT 120)
set_tests_properties(systemd_units_verify PROPERTIES SKIP_RETURN_CODE 77)
rigdrive_add_gtest(NAME test_sdo_params SOURCES test_sdo_params.cpp
  LIBS rigdrive::status LABELS status TIMEOUT 60)
