// The bus rigdrived's loop talks over: SocketCAN on bus.interface, or the embedded simulator
// (--bus sim), whose thread is started here, before the loop.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "rigdrive/daemon/config.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"
#include "rigdrive/plant/bus_sim.hpp"

namespace rigdrive::daemon {

// The bus the loop talks over: SocketCAN, or the embedded simulator (its thread started here,
// before the loop).
struct DaemonBus {
  std::unique_ptr<hal::CanBus> socket_bus;
  std::unique_ptr<plant::EmbeddedRig> rig;
  hal::CanBus* bus = nullptr;
};

// nullopt on success, else the error (logged by the caller as critical).
std::optional<std::string> open_bus(const Config& cfg, const plant::BusSimConfig& sim_cfg,
                                    DaemonBus& out);

}  // namespace rigdrive::daemon
