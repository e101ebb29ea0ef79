# plant_sim: the 4-DOF drill-string model, the rig's CAN nodes, the simulated rig on a bus, the
# offline closed loop and the rigdrive-sim executable. One folder and one include directory per
# library; the arrows point down: app -> closed_loop -> (control, plant); app -> bus_sim ->
# (plant, nodes -> hal).

# The model (rigdrive::plant): dynamics, adaptive-step integrator, contact, metrics, offline runner.
add_library(rigdrive_plant
  src/dynamics.cpp
  src/cartesian.cpp
  src/bit_rock.cpp
  src/plant.cpp
  src/metrics.cpp
  src/runner.cpp)
add_library(rigdrive::plant ALIAS rigdrive_plant)
target_include_directories(rigdrive_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_plant PUBLIC Eigen3::Eigen rigdrive::state rigdrive::rig
  PRIVATE rigdrive_flags)

# The rig's CAN nodes over hal::CanBus (drive, encoder, displacement probes; injected faults).
add_library(rigdrive_plant_nodes STATIC nodes/src/rig_nodes.cpp nodes/src/faults.cpp)
target_include_directories(rigdrive_plant_nodes PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/nodes/include)
target_link_libraries(rigdrive_plant_nodes PUBLIC rigdrive::hal PRIVATE rigdrive_flags)

# The simulated rig on a bus (the loop of `rigdrive-sim run`) and EmbeddedRig: that loop on its
# own thread over hal's in-process bus. rigdrived links this for `--bus sim`; the daemon core
# library does not.
add_library(rigdrive_bus_sim STATIC bus_sim/src/bus_sim.cpp)
add_library(rigdrive::bus_sim ALIAS rigdrive_bus_sim)
target_include_directories(rigdrive_bus_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/bus_sim/include)
target_link_libraries(rigdrive_bus_sim PUBLIC rigdrive::plant rigdrive_plant_nodes rigdrive::hal
  Threads::Threads PRIVATE rigdrive_flags)

# The offline closed loop: a controller as the torque source of the offline runner, and its
# metrics. Above both control and the plant, so neither depends on the other.
add_library(rigdrive_closed_loop STATIC closed_loop/src/closed_loop.cpp)
add_library(rigdrive::closed_loop ALIAS rigdrive_closed_loop)
target_include_directories(rigdrive_closed_loop PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/closed_loop/include)
target_link_libraries(rigdrive_closed_loop PUBLIC rigdrive::control rigdrive::plant
  PRIVATE rigdrive_flags)

# The shipped nodes' EDS built in (app/builtin_eds.hpp): `rigdrive-sim run` plays CANopen slaves
# by default. Re-generated when an EDS changes.
foreach(role drive encoder displacement)
  set(eds_file ${PROJECT_SOURCE_DIR}/config/eds/rig_${role}.eds)
  file(READ ${eds_file} RIGDRIVE_EDS_${role})
  string(FIND "${RIGDRIVE_EDS_${role}}" ")rigdrive_eds\"" bad)
  if(NOT bad EQUAL -1)
    message(FATAL_ERROR "${eds_file} contains the raw-string delimiter of builtin_eds.cpp.in")
  endif()
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${eds_file})
endforeach()
configure_file(app/builtin_eds.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_eds.cpp @ONLY)

# Subcommands as a library so tests can call them with their own streams; main.cpp dispatches.
add_library(rigdrive_sim_cli STATIC app/offline.cpp app/offline_control.cpp app/run_command.cpp
  app/run_config.cpp app/scenario.cpp ${CMAKE_CURRENT_BINARY_DIR}/builtin_eds.cpp)
target_include_directories(rigdrive_sim_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/app)
target_link_libraries(rigdrive_sim_cli PUBLIC rigdrive::plant rigdrive_plant_nodes rigdrive_bus_sim
  rigdrive::closed_loop rigdrive::unix_listener
  PRIVATE nlohmann_json::nlohmann_json rigdrive_common rigdrive_hal_json rigdrive_flags)

add_executable(rigdrive-sim app/main.cpp)
target_link_libraries(rigdrive-sim PRIVATE rigdrive_sim_cli rigdrive_flags)
