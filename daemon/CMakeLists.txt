# daemon/: core (RT loop, state machine, config, persistence, rigdrived), status (JSON socket server),
# cli (the `rigdrive` command). Each part owns its CMakeLists.txt.
foreach(part status core cli)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
