# rigdrive_status: the status socket server (non-RT thread), its protocol, a small blocking
# client, the human-readable status renderer (shared by the CLI and the tests) and the typed
# parameters of the sdo_read/sdo_write requests (shared by the daemon and the CLI).
add_library(rigdrive_status
  src/status_protocol.cpp
  src/status_server.cpp
  src/status_client.cpp
  src/status_format.cpp
  src/sdo_params.cpp)
add_library(rigdrive::status ALIAS rigdrive_status)
target_include_directories(rigdrive_status PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_status
  PUBLIC nlohmann_json::nlohmann_json
  PRIVATE spdlog::spdlog rigdrive::unix_listener rigdrive::common rigdrive::hal rigdrive_flags)
