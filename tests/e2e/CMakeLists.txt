# End-to-end: rigdrive-sim run + rigdrived on real vcan (label vcan: native or in scripts/vcan-vm).
rigdrive_add_gtest(NAME e2e_daemon_vcan_test SOURCES test_e2e_vcan.cpp LIBS rigdrive_status
  LABELS vcan TIMEOUT 600)
target_compile_definitions(e2e_daemon_vcan_test PRIVATE
  RIGDRIVED_BIN="$<TARGET_FILE:rigdrived>" RIGDRIVE_SIM_BIN="$<TARGET_FILE:rigdrive-sim>")
add_dependencies(e2e_daemon_vcan_test rigdrived rigdrive-sim)
