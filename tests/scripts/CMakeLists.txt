# The Python tools people run (scripts/plot, scripts/progress.py) on real simulator output.
add_test(NAME scripts_plot COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_plot.py)
set_tests_properties(scripts_plot PROPERTIES TIMEOUT 300
  ENVIRONMENT "RIGDRIVE_SIM_BIN=$<TARGET_FILE:rigdrive-sim>;RIGDRIVE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
# The demo (the main job) on the embedded simulator bus: rigdrived, rigdrive-sim and rigdrive built.
add_test(NAME scripts_demo COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_demo.py)
set_tests_properties(scripts_demo PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE
  ENVIRONMENT "RIGDRIVE_BUILD_DIR=${PROJECT_BINARY_DIR};RIGDRIVE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
