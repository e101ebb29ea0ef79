# Fuzzing (docs/reliability.md). Every harness fuzz_<name>.cpp defines LLVMFuzzerTestOneInput and states
# its properties with FUZZ_CHECK. Two builds of each:
#   - RIGDRIVE_FUZZ=ON (clang): fuzz_<name>, a libFuzzer executable with ASan + UBSan, run by
#     scripts/fuzz.sh over tests/fuzz/<name>/corpus;
#   - every normal build (GCC too): replay_<name> + a ctest `fuzz_regress.<name>` that replays
#     the committed seed corpus and every input that ever crashed (tests/fuzz/<name>/regressions).
set(RIGDRIVE_FUZZ_HARNESSES
  can_frame cia402 status_request daemon_config sim_config theta fault_command eds sdo)
set(fuzz_libs_can_frame rigdrive_hal)
set(fuzz_libs_cia402 rigdrive_hal)
set(fuzz_libs_status_request rigdrive_status)
set(fuzz_libs_daemon_config rigdrive_daemon_core rigdrive_control)
set(fuzz_libs_sim_config rigdrive_sim_cli)
set(fuzz_libs_theta rigdrive_daemon_core)
set(fuzz_libs_fault_command rigdrive_plant_nodes)
set(fuzz_libs_eds rigdrive_hal)
set(fuzz_libs_sdo rigdrive_hal)

if(RIGDRIVE_BUILD_TESTS)
  add_library(rigdrive_fuzz_replay OBJECT replay_main.cpp)
  target_link_libraries(rigdrive_fuzz_replay PRIVATE rigdrive_flags)
endif()
foreach(h IN LISTS RIGDRIVE_FUZZ_HARNESSES)
  if(RIGDRIVE_FUZZ)
    add_executable(fuzz_${h} fuzz_${h}.cpp)
    target_link_libraries(fuzz_${h} PRIVATE ${fuzz_libs_${h}} rigdrive_flags)
    target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  endif()
  if(RIGDRIVE_BUILD_TESTS)
    add_executable(replay_${h} fuzz_${h}.cpp)
    target_link_libraries(replay_${h} PRIVATE rigdrive_fuzz_replay ${fuzz_libs_${h}} rigdrive_flags)
    add_test(NAME fuzz_regress.${h}
      COMMAND replay_${h} ${CMAKE_CURRENT_SOURCE_DIR}/${h}/corpus
              ${CMAKE_CURRENT_SOURCE_DIR}/${h}/regressions)
    set_tests_properties(fuzz_regress.${h} PROPERTIES TIMEOUT 120 LABELS fuzz)
  endif()
endforeach()
