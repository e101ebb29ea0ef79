# plant_sim: the 4-DOF drill-string model (library rigdrive_plant) and the simulator executable.

add_library(rigdrive_plant
  src/params.cpp
  src/dynamics.cpp
  src/plant.cpp
  src/metrics.cpp
  src/runner.cpp)
add_library(rigdrive::plant ALIAS rigdrive_plant)
target_include_directories(rigdrive_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_plant PUBLIC Eigen3::Eigen PRIVATE rigdrive_flags)

# Subcommands as a library so tests can call them with their own streams; main.cpp dispatches.
add_library(rigdrive_sim_cli STATIC app/offline.cpp)
target_include_directories(rigdrive_sim_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/app)
target_link_libraries(rigdrive_sim_cli PUBLIC rigdrive::plant PRIVATE nlohmann_json::nlohmann_json
  rigdrive_flags rigdrive::closed_loop)

add_executable(rigdrive-sim app/main.cpp)
target_link_libraries(rigdrive-sim PRIVATE rigdrive_sim_cli rigdrive_flags)

# Bus side (owned with hal): the rig's CAN nodes over hal::CanBus, and `rigdrive-sim run`.
add_library(rigdrive_plant_nodes STATIC src/nodes/rig_nodes.cpp src/nodes/faults.cpp)
target_include_directories(rigdrive_plant_nodes PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_plant_nodes PUBLIC rigdrive::hal PRIVATE rigdrive_flags)
target_sources(rigdrive_sim_cli PRIVATE app/run_command.cpp app/run_config.cpp)
target_link_libraries(rigdrive_sim_cli PUBLIC rigdrive_plant_nodes PRIVATE rigdrive_common)

# The simulated rig on a bus (the loop of `rigdrive-sim run`) and EmbeddedRig: that loop on its
# own thread over hal's in-process bus. rigdrived links this for `--bus sim`; the daemon core
# library does not (daemon -> control, hal; plant_sim -> hal).
add_library(rigdrive_bus_sim STATIC src/bus_sim/bus_sim.cpp)
add_library(rigdrive::bus_sim ALIAS rigdrive_bus_sim)
target_include_directories(rigdrive_bus_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_bus_sim PUBLIC rigdrive::plant rigdrive_plant_nodes rigdrive::hal
  Threads::Threads PRIVATE rigdrive_flags)
target_link_libraries(rigdrive_sim_cli PUBLIC rigdrive_bus_sim)
