# rigdrive_common: header-only helpers shared by the daemon and the simulator (no CAN, no control):
# strict JSON input.
add_library(rigdrive_common INTERFACE)
add_library(rigdrive::common ALIAS rigdrive_common)
target_include_directories(rigdrive_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_common INTERFACE nlohmann_json::nlohmann_json)

# rigdrive_state: the state layout (state_index.hpp) shared by the plant, control and the daemon.
add_library(rigdrive_state INTERFACE)
add_library(rigdrive::state ALIAS rigdrive_state)
target_include_directories(rigdrive_state INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)

# rigdrive_unix_listener: the listening Unix socket of rigdrived's status socket and of
# rigdrive-sim's control socket (one policy for a stale or live socket at the path).
add_library(rigdrive_unix_listener STATIC src/unix_listener.cpp)
add_library(rigdrive::unix_listener ALIAS rigdrive_unix_listener)
target_include_directories(rigdrive_unix_listener PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_unix_listener PRIVATE rigdrive_flags)

# rigdrive_rig: the rig file (rig.hpp) and the model's parameter table (rig_params.hpp): the one
# description of a rig that the simulator, the controllers' design and the daemon read.
add_library(rigdrive_rig STATIC src/rig_params.cpp src/rig.cpp)
add_library(rigdrive::rig ALIAS rigdrive_rig)
target_include_directories(rigdrive_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_rig PUBLIC nlohmann_json::nlohmann_json PRIVATE rigdrive_flags)
set_target_properties(rigdrive_rig PROPERTIES POSITION_INDEPENDENT_CODE ON)
