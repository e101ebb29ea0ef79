# hal tests. Host: codec, DBC agreement, CiA 402, NMT, fake bus, in-process bus.
# vcan (run on real vcan, in scripts/vcan-vm here): SocketCAN behaviour, can-utils interop.
set(RIGDRIVE_DBC_FILE ${PROJECT_SOURCE_DIR}/hal/rig.dbc)

rigdrive_add_gtest(NAME test_hal_codec SOURCES test_protocol_codec.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_dbc SOURCES test_protocol_dbc.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_bus_budget SOURCES test_bus_budget.cpp LIBS rigdrive_hal TIMEOUT 60)
target_compile_definitions(test_hal_dbc PRIVATE RIGDRIVE_DBC_FILE="${RIGDRIVE_DBC_FILE}")
rigdrive_add_gtest(NAME test_hal_cia402 SOURCES test_cia402.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_canopen SOURCES test_canopen.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_sdo SOURCES test_sdo.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_sdo_relay SOURCES test_sdo_relay.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_fake_bus SOURCES test_fake_bus.cpp test_socketcan_open.cpp test_rx_stamps.cpp
  LIBS rigdrive_hal TIMEOUT 60)

rigdrive_add_gtest(NAME test_hal_inproc_bus SOURCES test_inproc_bus.cpp LIBS rigdrive_hal
  TIMEOUT 60)

rigdrive_add_gtest(NAME test_hal_vcan SOURCES test_vcan_socketcan.cpp
  LIBS rigdrive_hal rigdrive_test_support
  LABELS vcan TIMEOUT 120)
# The vcan guest always sees the build tree; give it a copy of the DBC there (kept in sync by
# configure_file).
configure_file(${RIGDRIVE_DBC_FILE} ${CMAKE_CURRENT_BINARY_DIR}/rig.dbc COPYONLY)
target_compile_definitions(test_hal_vcan PRIVATE
  RIGDRIVE_DBC_FILE="${CMAKE_CURRENT_BINARY_DIR}/rig.dbc")

# CANopen master pieces: EDS reader, and EDS <-> DBC <-> codec agreement of the shipped EDS files.
rigdrive_add_gtest(NAME test_hal_eds SOURCES test_eds.cpp LIBS rigdrive_hal TIMEOUT 60)
rigdrive_add_gtest(NAME test_hal_eds_dbc SOURCES test_eds_dbc.cpp LIBS rigdrive_hal TIMEOUT 60)
target_compile_definitions(test_hal_eds_dbc PRIVATE RIGDRIVE_DBC_FILE="${RIGDRIVE_DBC_FILE}"
  RIGDRIVE_EDS_DIR="${PROJECT_SOURCE_DIR}/config/eds")

# The RT-path CANopen master and its per-node drivers, on the in-process bus.
rigdrive_add_gtest(NAME test_hal_rig_master SOURCES test_rig_master.cpp LIBS rigdrive_hal TIMEOUT 60)

# hal's layers depend one way (scripts/check_hal_layers.py, docs/can-protocol.md): the tree as it
# is, and a copy with one include the wrong way that the check must find.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME HalLayers.IncludesGoOneWay
  COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_hal_layers.py
    ${PROJECT_SOURCE_DIR}/hal)
add_test(NAME HalLayers.AnIncludeTheWrongWayIsFound
  COMMAND sh -c "d=$(mktemp -d) && cp -r '${PROJECT_SOURCE_DIR}/hal' \"$d/\" && echo '#include \"rigdrive/hal/master/master.hpp\"' >> \"$d/hal/src/transport/can_bus.cpp\" && '${Python3_EXECUTABLE}' '${PROJECT_SOURCE_DIR}/scripts/check_hal_layers.py' \"$d/hal\"; rc=$?; rm -rf \"$d\"; test $rc -eq 1")

# The signal map: presets, plan, table, device units, gear, its JSON section.
rigdrive_add_gtest(NAME test_hal_signal_map SOURCES test_signal_map.cpp
  LIBS rigdrive_hal rigdrive_hal_json TIMEOUT 60)

# hal/rig.dbc is generated from the signal map (`rigdrive dbc`, hal/codec/dbc.hpp): the shipped
# file is exactly what the shipped config's map gives, and a bad config is refused with exit 2.
add_test(NAME DbcCli.TheShippedRigDbcIsWhatTheShippedConfigGenerates
  COMMAND sh -c "'$<TARGET_FILE:rigdrive>' dbc --config '${PROJECT_SOURCE_DIR}/config/rigdrive.json' | diff -u '${RIGDRIVE_DBC_FILE}' -")
add_test(NAME DbcCli.ABadMapIsRefusedNamingTheKey
  COMMAND sh -c "f=$(mktemp) && echo '{\"bus\": {\"signals\": {\"encoder\": \"cia999\"}}}' > \"$f\"; out=$('$<TARGET_FILE:rigdrive>' dbc --config \"$f\" 2>&1); rc=$?; rm -f \"$f\"; echo \"$out\"; test $rc -eq 2 && echo \"$out\" | grep -q 'bus.signals.encoder: unknown encoder preset' && '$<TARGET_FILE:rigdrive>' dbc; test $? -eq 2")
