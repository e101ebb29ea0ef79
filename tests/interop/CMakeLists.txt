# Interoperability with an independent CANopen stack (issue 12, docs/interop.md): the drive node
# (drive.js) or a CiA 406 encoder (encoder.js) played by node-canopen (npm modules from `npm ci`
# here, by scripts/setup.sh), the plant by rigdrive-sim run --external-drive / --external-encoder,
# rigdrived booting and controlling it over real vcan
# (label vcan: natively or in scripts/vcan-vm, which has vcan0 and vcan1).
rigdrive_add_gtest(NAME interop_vcan_test SOURCES test_interop_vcan.cpp LIBS rigdrive_status
  LABELS vcan TIMEOUT 900)
target_compile_definitions(interop_vcan_test PRIVATE RIGDRIVED_BIN="$<TARGET_FILE:rigdrived>"
  RIGDRIVE_SIM_BIN="$<TARGET_FILE:rigdrive-sim>"
  RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds"
  RIGDRIVE_EXAMPLE_CONFIG="${PROJECT_SOURCE_DIR}/config/rigdrive.json"
  RIGDRIVE_INTEROP_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
add_dependencies(interop_vcan_test rigdrived rigdrive-sim)
