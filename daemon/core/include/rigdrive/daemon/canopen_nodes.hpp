// The CANopen boot of the nodes while rigdrived runs (bus.canopen.boot; issue 12 "Bad input and
// safety"), as the status socket shows it. The boot itself is the master's boot service
// (hal/boot_service.hpp: its own non-RT thread, through the master's SDO relay); here is only
// what the daemon adds: the status "canopen" object and the glue to the loop.
#pragma once

#include <nlohmann/json.hpp>

#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/hal/master/boot_service.hpp"

namespace rigdrive::daemon {

using hal::NodeBootState;

// status "canopen": per node booted, booting, boots, failures, retries, message, object, abort
// code (text).
// Each of the rig's roles (an absent one is left out).
[[nodiscard]] nlohmann::json canopen_status_json(const hal::BootService& boots,
                                                 hal::NodeSet roles = {});

// The boot service's view of the running loop (its relay, its booted flags, the relay's two
// periods of latency). on_result runs on the service's thread after each boot.
[[nodiscard]] hal::BootService::LoopSide loop_side(
    RtLoop& loop, int64_t retry_after_ns,
    std::function<void(hal::NodeRole, hal::BootCause, const NodeBootState&)> on_result = {});

// A loop event: a node's boot-up goes to the boot service. True when a boot was queued.
bool forward_boot_up(hal::BootService& boots, const LoopEvent& e);

}  // namespace rigdrive::daemon
