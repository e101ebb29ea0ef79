# Plant benchmarks: ns per RK4 sub-step and simulated seconds per wall second (20 s open loop).
add_executable(bench_plant bench_plant.cpp)
target_link_libraries(bench_plant PRIVATE rigdrive::plant benchmark::benchmark rigdrive_flags)

# Convergence study behind the integrator defaults (prints tables; see docs/model.md).
add_executable(plant_step_study plant_step_study.cpp)
target_link_libraries(plant_step_study PRIVATE rigdrive::plant rigdrive_flags)

# Simulator speed, open loop and closed loop, against the RK4 step bounds (docs/performance.md).
add_executable(bench_sim_speed bench_sim_speed.cpp)
target_link_libraries(bench_sim_speed PRIVATE rigdrive::closed_loop benchmark::benchmark
  rigdrive_flags)
