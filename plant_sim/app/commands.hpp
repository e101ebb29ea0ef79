#pragma once
// Subcommands of rigdrive-sim. Each takes its arguments (after the subcommand name) and the
// output streams, and returns the process exit code (0 ok, 1 run failed, 2 bad usage).

#include <iosfwd>
#include <span>
#include <string>

namespace rigdrive::plant::app {

using Args = std::span<const std::string>;

int offline_command(Args args, std::ostream& out, std::ostream& err);
void offline_usage(std::ostream& os);

int run_command(Args args, std::ostream& out, std::ostream& err);  // run_command.cpp

}  // namespace rigdrive::plant::app
