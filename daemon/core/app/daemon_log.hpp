// rigdrived's journal: the logger (journald priorities under systemd) and what the operator reads
// of the loop's events and of the node boots.
#pragma once

#include <string>

#include "rigdrive/daemon/canopen_nodes.hpp"
#include "rigdrive/daemon/config.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/hal/master/boot_service.hpp"

namespace rigdrive::daemon {

void setup_logging(bool foreground, const std::string& level);
// One event of the RT loop (its ring, drained on the non-RT thread).
void log_event(const LoopEvent& e, const RtLoop& loop);
// A boot by the boot service (its thread).
void log_boot(const Config& cfg, hal::BootCause cause, const NodeBootState& st);

}  // namespace rigdrive::daemon
