// rigdrived as a function: argv in, exit code out. main() only calls run_daemon().
//   0  clean stop (SIGTERM/SIGINT: torque ramped to 0, drive disabled, Θ saved)
//   1  runtime failure (bus cannot be opened, socket cannot be bound, ...)
//   2  bad command line or configuration (one message naming what is wrong; nothing started)
#pragma once

#include <optional>
#include <span>
#include <string>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/config.hpp"

namespace rigdrive::daemon {

int run_daemon(std::span<const char* const> argv);

// The validator rigdrived gives parse_config: known controller, settings accepted, validate().
std::optional<std::string> validate_controller_config(const Config& cfg);

}  // namespace rigdrive::daemon
