# control: the adaptive fuzzy H-infinity law, baselines, design helpers. No I/O, no clocks.
add_library(rigdrive_control
  src/controllers.cpp
  src/design.cpp
  src/factory.cpp
  src/fuzzy.cpp
  src/sampled.cpp
  src/settings.cpp
  src/whirl.cpp)
add_library(rigdrive::control ALIAS rigdrive_control)
target_include_directories(rigdrive_control PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rigdrive_control PUBLIC Eigen3::Eigen PRIVATE rigdrive_flags)
set_target_properties(rigdrive_control PROPERTIES POSITION_INDEPENDENT_CODE ON)
