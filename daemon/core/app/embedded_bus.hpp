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

}  // namespace rigdrive::daemon
