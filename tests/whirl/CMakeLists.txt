# Whirl damping: tests and the study tool behind docs/whirl-damping.md.
rigdrive_add_gtest(NAME test_whirl SOURCES test_whirl.cpp
  LIBS rigdrive::control rigdrive::plant rigdrive_test_support
  TIMEOUT 120)

add_executable(whirl_study whirl_study.cpp)
target_link_libraries(whirl_study PRIVATE rigdrive::control rigdrive::estimator rigdrive::plant
  nlohmann_json::nlohmann_json rigdrive_flags)
