# Plant model tests: laws of physics (symmetry, energy, independent derivation, convergence).
rigdrive_add_gtest(NAME test_plant_dynamics SOURCES test_plant_dynamics.cpp LIBS rigdrive::plant
  TIMEOUT 60)
rigdrive_add_gtest(NAME test_plant_integrator SOURCES test_plant_integrator.cpp
  LIBS rigdrive::plant TIMEOUT 120)
rigdrive_add_gtest(NAME test_plant_cli SOURCES test_plant_cli.cpp LIBS rigdrive_sim_cli
  TIMEOUT 60)
rigdrive_add_gtest(NAME test_plant_metrics SOURCES test_plant_metrics.cpp LIBS rigdrive::plant
  TIMEOUT 60)
