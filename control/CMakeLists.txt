# control: the adaptive fuzzy H-infinity law, baselines, design helpers. No I/O, no clocks.
add_library(rigdrive_control
  src/controllers.cpp
  src/design.cpp
  src/factory.cpp
  src/fuzzy.cpp
  src/kernels.cpp
  src/vexp.cpp
  src/sampled.cpp
  src/settings.cpp
  src/whirl.cpp
  src/torsion.cpp
  src/rig_defaults.cpp)
add_library(rigdrive::control ALIAS rigdrive_control)
target_include_directories(rigdrive_control PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_control PUBLIC Eigen3::Eigen rigdrive::state rigdrive::rig
  PRIVATE rigdrive_flags)
set_target_properties(rigdrive_control PROPERTIES POSITION_INDEPENDENT_CODE ON)

# estimator: the controller's state from what the rig's sensors send (probes, encoder, drive), as
# rigdrived runs it and as the studies use it. Pure and allocation-free per update.
add_library(rigdrive_estimator STATIC estimator/src/estimator.cpp)
add_library(rigdrive::estimator ALIAS rigdrive_estimator)
target_include_directories(rigdrive_estimator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/estimator/include)
target_link_libraries(rigdrive_estimator PUBLIC rigdrive::state
  PRIVATE rigdrive::control Eigen3::Eigen rigdrive_flags)

# The kernels with AVX2 + FMA versions (control/src/cpu_dispatch.hpp): no implicit contraction of
# a * b + c into a fused multiply-add; they fuse only where they say so.
set_source_files_properties(src/kernels.cpp src/vexp.cpp src/fuzzy.cpp
  PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
