# hal benchmarks: codec and one control period's bus work over FakeBus (no kernel involved).
add_executable(bench_hal bench_hal.cpp)
target_link_libraries(bench_hal PRIVATE rigdrive_hal rigdrive_plant_nodes benchmark::benchmark
  benchmark::benchmark_main rigdrive_flags)
