# rigdrive_common: header-only helpers shared by the daemon and the simulator (no CAN, no control).
add_library(rigdrive_common INTERFACE)
add_library(rigdrive::common ALIAS rigdrive_common)
target_include_directories(rigdrive_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_common INTERFACE nlohmann_json::nlohmann_json)
