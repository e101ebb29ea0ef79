include(GoogleTest)
# Helpers shared by test binaries (support/): the allocation counter, the vcan interface name.
add_library(rigdrive_test_support INTERFACE)
target_include_directories(rigdrive_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/support)
# One folder per library/feature area; each owns its CMakeLists.txt.
foreach(area plant control whirl hal daemon status vm e2e interop fuzz scripts)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()
