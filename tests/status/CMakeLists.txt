rigdrive_add_gtest(NAME test_status_protocol SOURCES test_status_protocol.cpp
  LIBS rigdrive::status LABELS status TIMEOUT 60)
rigdrive_add_gtest(NAME test_status_server SOURCES test_status_server.cpp
  LIBS rigdrive::status Threads::Threads LABELS status TIMEOUT 120)
rigdrive_add_gtest(NAME test_status_cli SOURCES test_status_cli.cpp
  LIBS rigdrive::status Threads::Threads LABELS status TIMEOUT 120)
target_compile_definitions(test_status_cli PRIVATE RIGDRIVE_CLI_PATH="$<TARGET_FILE:rigdrive>")
add_dependencies(test_status_cli rigdrive)
