# End-to-end: rigdrive-sim run + rigdrived on real vcan (label vcan: native or in scripts/vcan-vm).
rigdrive_add_gtest(NAME e2e_daemon_vcan_test SOURCES test_e2e_vcan.cpp LIBS rigdrive_status
  LABELS vcan TIMEOUT 600)
target_compile_definitions(e2e_daemon_vcan_test PRIVATE
  RIGDRIVED_BIN="$<TARGET_FILE:rigdrived>" RIGDRIVE_SIM_BIN="$<TARGET_FILE:rigdrive-sim>")
add_dependencies(e2e_daemon_vcan_test rigdrived rigdrive-sim)

# rigdrived over the embedded simulator bus (--bus sim): native, no vcan needed.
foreach(t rigdrived_sim bus_vs_offline canopen_sim)
  rigdrive_add_gtest(NAME e2e_${t}_test SOURCES test_${t}.cpp LIBS rigdrive_status TIMEOUT 180)
  add_dependencies(e2e_${t}_test rigdrived rigdrive-sim)
endforeach()
# The same comparison against rigdrive-sim run over real vcan (the test VM here).
rigdrive_add_gtest(NAME e2e_bus_vs_offline_vcan_test SOURCES test_bus_vs_offline_vcan.cpp
  LIBS rigdrive_status LABELS vcan TIMEOUT 600)
add_dependencies(e2e_bus_vs_offline_vcan_test rigdrived rigdrive-sim)
# The CANopen boot of the simulator's slaves over real vcan (issue 12).
rigdrive_add_gtest(NAME e2e_canopen_vcan_test SOURCES test_canopen_vcan.cpp
  LIBS rigdrive_status LABELS vcan TIMEOUT 600)
add_dependencies(e2e_canopen_vcan_test rigdrived rigdrive-sim)
foreach(t e2e_rigdrived_sim_test e2e_bus_vs_offline_test e2e_bus_vs_offline_vcan_test
    e2e_canopen_sim_test e2e_canopen_vcan_test)
  target_compile_definitions(${t} PRIVATE RIGDRIVED_BIN="$<TARGET_FILE:rigdrived>"
    RIGDRIVE_SIM_BIN="$<TARGET_FILE:rigdrive-sim>"
    RIGDRIVE_EXAMPLE_CONFIG="${PROJECT_SOURCE_DIR}/config/rigdrive.json"
    RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds"
    RIGDRIVE_CLI_BIN="$<TARGET_FILE:rigdrive>")
  add_dependencies(${t} rigdrive)
endforeach()

# Fault injection on real vcan (issue 10, docs/reliability.md §4): one ctest entry per case.
rigdrive_add_gtest(NAME e2e_faults_vcan_test SOURCES test_faults_vcan.cpp
  LIBS rigdrive_status rigdrive_hal LABELS vcan TIMEOUT 300)
# rigdrived's Θ persistence under SIGKILL, a full and a read-only state directory, over the
# embedded simulator bus (no CAN needed: persistence does not depend on the bus).
rigdrive_add_gtest(NAME e2e_daemon_persistence_test SOURCES test_daemon_persistence.cpp
  LIBS rigdrive_status TIMEOUT 300)
foreach(t e2e_faults_vcan_test e2e_daemon_persistence_test)
  target_compile_definitions(${t} PRIVATE RIGDRIVED_BIN="$<TARGET_FILE:rigdrived>"
    RIGDRIVE_SIM_BIN="$<TARGET_FILE:rigdrive-sim>")
  add_dependencies(${t} rigdrived rigdrive-sim)
endforeach()
