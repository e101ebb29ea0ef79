# hal: CAN bus boundary (SocketCAN + fake bus), CANopen/CiA 402 subset, the rig bus protocol.
add_library(rigdrive_hal STATIC
  src/boot_service.cpp
  src/can_bus.cpp
  src/canopen.cpp
  src/cia402.cpp
  src/eds.cpp
  src/fake_bus.cpp
  src/inproc_bus.cpp
  src/master.cpp
  src/node_drivers.cpp
  src/object_dictionary.cpp
  src/protocol.cpp
  src/rig_layout.cpp
  src/rig_master.cpp
  src/sdo.cpp
  src/sdo_relay.cpp
  src/socketcan_bus.cpp)
add_library(rigdrive::hal ALIAS rigdrive_hal)
target_include_directories(rigdrive_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_hal PUBLIC Threads::Threads PRIVATE rigdrive_flags)
