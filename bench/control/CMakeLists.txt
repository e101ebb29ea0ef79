# Controller step timing and the fuzzylite reference (Debian libfuzzylite-dev, via pkg-config).
pkg_check_modules(FUZZYLITE IMPORTED_TARGET fuzzylite)
if(FUZZYLITE_FOUND)
  add_executable(bench_control bench_controller.cpp)
  target_link_libraries(bench_control PRIVATE rigdrive::control PkgConfig::FUZZYLITE
    benchmark::benchmark rigdrive_flags)
else()
  message(STATUS "fuzzylite not found: bench_control not built")
endif()
