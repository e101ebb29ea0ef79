# hal: CAN bus boundary (SocketCAN + fake bus), CANopen/CiA 402 subset, the rig bus protocol.
add_library(rigdrive_hal STATIC
  src/canopen/cia402.cpp
  src/canopen/eds.cpp
  src/canopen/nmt.cpp
  src/canopen/sdo.cpp
  src/canopen/sdo_relay.cpp
  src/codec/protocol.cpp
  src/codec/rig_layout.cpp
  src/codec/dbc.cpp
  src/codec/signal_map.cpp
  src/master/boot_service.cpp
  src/master/master.cpp
  src/master/node_boot.cpp
  src/master/node_drivers.cpp
  src/slave/object_dictionary.cpp
  src/transport/can_bus.cpp
  src/transport/fake_bus.cpp
  src/transport/inproc_bus.cpp
  src/transport/socketcan_bus.cpp)
add_library(rigdrive::hal ALIAS rigdrive_hal)
target_include_directories(rigdrive_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_hal PUBLIC Threads::Threads PRIVATE rigdrive_flags)

# The signal map as a JSON config section (rigdrived's bus.signals, rigdrive-sim's): hal itself
# has no JSON.
add_library(rigdrive_hal_json STATIC src/codec/signal_map_json.cpp)
add_library(rigdrive::hal_json ALIAS rigdrive_hal_json)
target_link_libraries(rigdrive_hal_json PUBLIC rigdrive_hal rigdrive::common PRIVATE rigdrive_flags)
