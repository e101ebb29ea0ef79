# Plant model tests: laws of physics (symmetry, energy, independent derivation, convergence),
# and the simulator around the model: the offline CLI, the bus nodes, `rigdrive-sim run`.
rigdrive_add_gtest(NAME test_plant_dynamics SOURCES test_plant_dynamics.cpp LIBS rigdrive::plant
  TIMEOUT 60)
rigdrive_add_gtest(NAME test_plant_integrator SOURCES test_plant_integrator.cpp
  LIBS rigdrive::plant TIMEOUT 120)
rigdrive_add_gtest(NAME test_plant_cli SOURCES test_plant_cli.cpp LIBS rigdrive_sim_cli rigdrive_common
  TIMEOUT 60)
rigdrive_add_gtest(NAME test_closed_loop SOURCES test_closed_loop.cpp LIBS rigdrive::closed_loop
  TIMEOUT 120)
rigdrive_add_gtest(NAME test_plant_metrics SOURCES test_plant_metrics.cpp LIBS rigdrive::plant
  TIMEOUT 60)

# The simulator's bus nodes (plant_sim/nodes) over FakeBus, `rigdrive-sim run` bad input, and the
# simulator on real vcan against a scripted master (label vcan: native or in scripts/vcan-vm).
rigdrive_add_gtest(NAME test_sim_nodes SOURCES test_sim_nodes.cpp LIBS rigdrive_plant_nodes
  TIMEOUT 60)
# The simulator with an external drive: motor shaft frames on a second bus (issue 12 interop).
rigdrive_add_gtest(NAME test_sim_external_drive SOURCES test_sim_external_drive.cpp
  LIBS rigdrive_bus_sim TIMEOUT 60)
rigdrive_add_gtest(NAME test_sim_run_cli SOURCES test_sim_run_cli.cpp LIBS rigdrive_sim_cli
  TIMEOUT 60)
target_compile_definitions(test_sim_run_cli PRIVATE RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds"
  RIGDRIVE_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/config/scenarios")
rigdrive_add_gtest(NAME test_sim_vcan SOURCES test_sim_vcan.cpp LIBS rigdrive_hal
  rigdrive_test_support LABELS vcan TIMEOUT 240)
target_compile_definitions(test_sim_vcan PRIVATE RIGDRIVE_SIM_BIN="$<TARGET_FILE:rigdrive-sim>")
add_dependencies(test_sim_vcan rigdrive-sim)
# The nodes as CANopen slaves built from the shipped EDS files (config/eds/).
rigdrive_add_gtest(NAME test_sim_slaves SOURCES test_sim_slaves.cpp LIBS rigdrive_plant_nodes
  TIMEOUT 60)
target_compile_definitions(test_sim_slaves PRIVATE RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds")
# The master's boot of each node (hal/master/node_boot.hpp) against those slaves.
rigdrive_add_gtest(NAME test_canopen_boot SOURCES test_canopen_boot.cpp LIBS rigdrive_plant_nodes
  TIMEOUT 60)
target_compile_definitions(test_canopen_boot PRIVATE
  RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds")
rigdrive_add_gtest(NAME test_kernel_closed_loop SOURCES test_kernel_closed_loop.cpp
  LIBS rigdrive::closed_loop TIMEOUT 120)
rigdrive_add_gtest(NAME test_plant_cartesian SOURCES test_plant_cartesian.cpp LIBS rigdrive::plant
  TIMEOUT 120)
rigdrive_add_gtest(NAME test_plant_bit SOURCES test_plant_bit.cpp LIBS rigdrive::plant TIMEOUT 120)
rigdrive_add_gtest(NAME test_stick_slip SOURCES test_stick_slip.cpp LIBS rigdrive_sim_cli rigdrive_common
  TIMEOUT 120)
target_compile_definitions(test_stick_slip PRIVATE
  RIGDRIVE_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/config/scenarios")
target_compile_definitions(test_plant_cli PRIVATE
  RIGDRIVE_SCENARIO_DIR="${PROJECT_SOURCE_DIR}/config/scenarios")
# Timed and run-time model changes (a WOB step) in the bus simulator, and the CSV's T_bit.
rigdrive_add_gtest(NAME test_bus_sim_scenario SOURCES test_bus_sim_scenario.cpp
  LIBS rigdrive_bus_sim TIMEOUT 60)

# Any rig (issue 21, docs/rigs.md): the shipped controller with its defaults on every shipped rig
# file at the rig's periods, a family of 100 drawn rigs, 30 % model error, bad rig files.
rigdrive_add_gtest(NAME test_rigs SOURCES test_rigs.cpp LIBS rigdrive_sim_cli rigdrive_common
  TIMEOUT 900)
target_compile_definitions(test_rigs PRIVATE
  RIGDRIVE_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
target_include_directories(test_rigs PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
# The soft rig's tracking of issue 21 (not a test while it misses; docs/rigs.md).
add_executable(study_rigs study_rigs.cpp)
target_link_libraries(study_rigs PRIVATE rigdrive_sim_cli rigdrive_common rigdrive_flags)
target_compile_definitions(study_rigs PRIVATE RIGDRIVE_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
target_include_directories(study_rigs PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_include_directories(test_stick_slip PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
