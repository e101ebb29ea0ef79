// rigdrived's start-up, before anything touches the bus: the command line and the configuration,
// read and checked once (exit codes as in daemon.hpp).
#pragma once

#include <optional>
#include <span>

#include "rigdrive/daemon/cli_args.hpp"
#include "rigdrive/daemon/config.hpp"
#include "rigdrive/plant/bus_sim.hpp"

namespace rigdrive::daemon {

// What start-up settles before anything touches the bus: the command line and the configuration.
struct Startup {
  CliArgs args;
  Config cfg;
  plant::BusSimConfig sim;  // bus.sim, checked whatever the interface
};

// Command line and configuration: an exit code when rigdrived is done (help, version,
// --check-config, or 2 on any problem), nullopt when it is to run.
std::optional<int> read_startup(std::span<const char* const> argv, Startup& st);

}  // namespace rigdrive::daemon
