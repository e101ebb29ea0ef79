// rigdrived --bus sim: the embedded simulator bus. Only the rigdrived executable links the plant
// (rigdrive::bus_sim); the daemon core library knows nothing of it.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "rigdrive/daemon/config.hpp"
#include "rigdrive/plant/bus_sim.hpp"

namespace rigdrive::daemon {

// The simulator settings for cfg (bus.sim.*, node ids, the loop period as the lock-step period),
// or an error naming the key ("bus.sim.params.K_tor: ...").
std::optional<std::string> sim_config_from(const Config& cfg, plant::BusSimConfig& out);

// Where the simulator thread runs. In lock-step each SYNC waits for its answer, so with an RT loop
// the simulator shares the loop's CPU (rt.cpu) one SCHED_FIFO priority above it (99 at most):
// the SYNC the loop sends makes it run at once, it queues every sensor PDO and sleeps again
// before the loop's send returns, so the loop takes its samples without sleeping and no wake-up
// crosses CPUs (docs/performance.md §2). In real time the simulator is an ordinary thread.
plant::EmbeddedRig::Placement rig_placement(const Config& cfg);

}  // namespace rigdrive::daemon
