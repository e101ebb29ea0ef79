# Tests of the control library (fast: the whole area runs in seconds).
rigdrive_add_gtest(NAME test_control_fuzzy SOURCES test_fuzzy_basis.cpp LIBS rigdrive::control)
rigdrive_add_gtest(NAME test_control_design SOURCES test_design.cpp LIBS rigdrive::control)
rigdrive_add_gtest(NAME test_control_controller SOURCES test_controller.cpp LIBS rigdrive::control)
rigdrive_add_gtest(NAME test_control_adaptive_law SOURCES test_adaptive_law.cpp
  LIBS rigdrive::control)
rigdrive_add_gtest(NAME test_control_no_alloc SOURCES test_no_alloc.cpp
  LIBS rigdrive::control rigdrive_test_support)
rigdrive_add_gtest(NAME test_estimator SOURCES test_estimator.cpp LIBS rigdrive::estimator)
rigdrive_add_gtest(NAME test_control_sampled SOURCES test_sampled.cpp LIBS rigdrive::control)
rigdrive_add_gtest(NAME test_control_fast_kernel SOURCES test_fast_kernel.cpp
  LIBS rigdrive::control)
rigdrive_add_gtest(NAME test_control_torsion SOURCES test_torsion.cpp LIBS rigdrive::control)
