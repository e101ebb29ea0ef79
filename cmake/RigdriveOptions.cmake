# Flags shared by every project target: strict warnings, a portable x86-64 baseline
# (the binaries must also run in the TCG-emulated test VM, so never -march=native).
# -Werror only with RIGDRIVE_WERROR (ON in scripts/test.sh and CI): a user's compiler or build
# type may warn where ours does not, and that must not stop the build.
add_library(rigdrive_flags INTERFACE)
target_compile_options(rigdrive_flags INTERFACE -Wall -Wextra -Wshadow -Wconversion
  -Wno-sign-conversion)
if(RIGDRIVE_WERROR)
  target_compile_options(rigdrive_flags INTERFACE -Werror)
  # GCC 12 at -O3 reports -Wrestrict inside libstdc++'s char_traits for ordinary
  # "literal" + std::string concatenation (GCC PR 105329, fixed in GCC 13): it stays a warning
  # there, not an error, so the Release build of the tests and benchmarks is not stopped by it.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(rigdrive_flags INTERFACE -Wno-error=restrict)
  endif()
endif()
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_options(rigdrive_flags INTERFACE -march=x86-64 -mtune=generic)
endif()
if(RIGDRIVE_SANITIZE)
  # The sanitizers' instrumentation makes GCC 12 report maybe-uninitialized inside libstdc++
  # (std::function in <regex>) and Eigen, and mismatched-new-delete for the tests that replace
  # operator new/delete as a malloc/free pair: false positives at -O1, off in this build only
  # (the normal build keeps both on).
  target_compile_options(rigdrive_flags INTERFACE -fsanitize=address,undefined
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer -Wno-maybe-uninitialized -Wno-mismatched-new-delete)
  target_link_options(rigdrive_flags INTERFACE -fsanitize=address,undefined)
endif()

if(RIGDRIVE_FUZZ)
  # libFuzzer builds (scripts/fuzz.sh): every project target gets coverage instrumentation and
  # ASan + UBSan; the fuzz_* executables add -fsanitize=fuzzer (tests/fuzz/CMakeLists.txt).
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "RIGDRIVE_FUZZ=ON needs clang for libFuzzer: CC=clang CXX=clang++ cmake ...")
  endif()
  # RIGDRIVE_FUZZ_SANITIZERS: "address,undefined" (the default, every CI and regression run);
  # "undefined" for long runs at several times the speed, whose corpus is then replayed under
  # the default build (scripts/fuzz.sh --long, docs/reliability.md).
  set(RIGDRIVE_FUZZ_SANITIZERS "address,undefined" CACHE STRING
    "Sanitizers of the fuzz build (address,undefined or undefined)")
  if(NOT RIGDRIVE_FUZZ_SANITIZERS MATCHES "^(address,undefined|undefined)$")
    message(FATAL_ERROR "RIGDRIVE_FUZZ_SANITIZERS must be address,undefined or undefined, got '${RIGDRIVE_FUZZ_SANITIZERS}'")
  endif()
  target_compile_options(rigdrive_flags INTERFACE
    -fsanitize=fuzzer-no-link,${RIGDRIVE_FUZZ_SANITIZERS}
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
  target_link_options(rigdrive_flags INTERFACE -fsanitize=${RIGDRIVE_FUZZ_SANITIZERS})
endif()

# rigdrive_add_gtest(NAME <name> SOURCES <src...> LIBS <targets...> [LABELS <labels...>])
# One test binary per feature; each TEST becomes its own ctest entry (discovered at test time,
# so discovery also works inside the test VM).
function(rigdrive_add_gtest)
  cmake_parse_arguments(T "SERIAL" "NAME;TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main rigdrive_flags)
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set(props TIMEOUT ${T_TIMEOUT})
  if(T_LABELS)
    list(APPEND props LABELS "${T_LABELS}")
  endif()
  if(T_SERIAL)  # timing-sensitive: not beside other tests
    list(APPEND props RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${T_NAME} DISCOVERY_MODE PRE_TEST PROPERTIES ${props})
endfunction()
