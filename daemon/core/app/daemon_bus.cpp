#include "daemon_bus.hpp"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>
#include <vector>

#include "embedded_bus.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/transport/socketcan_bus.hpp"

namespace rigdrive::daemon {

std::optional<std::string> open_bus(const Config& cfg, const plant::BusSimConfig& sim_cfg,
                                    DaemonBus& out) {
  if (cfg.bus.interface == kSimInterface) {
    out.rig = std::make_unique<plant::EmbeddedRig>(sim_cfg);
    const plant::EmbeddedRig::Placement where = rig_placement(cfg);
    const plant::EmbeddedRig::PlacementResult placed = out.rig->start(where);
    out.bus = &out.rig->master_bus();
    spdlog::info(
        "embedded simulator bus: {}, x0 = {}, rig held at x0 until enabled: {}",
        sim_cfg.lockstep ? "lock-step (one period of rig time per SYNC)" : "real time",
        nlohmann::json(std::vector<double>(sim_cfg.x0.data(), sim_cfg.x0.data() + 8)).dump(),
        sim_cfg.hold_until_enabled);
    spdlog::info("embedded simulator thread: SCHED_FIFO {}, CPU {}",
                 where.fifo_priority <= 0 ? "not asked"
                 : placed.fifo_applied    ? std::to_string(where.fifo_priority)
                                          : std::to_string(where.fifo_priority) + " refused",
                 where.cpu < 0        ? "any"
                 : placed.cpu_applied ? std::to_string(where.cpu)
                                      : std::to_string(where.cpu) + " refused");
    return std::nullopt;
  }
  hal::SocketCanOptions bo;
  bo.interface = cfg.bus.interface;
  const hal::NodeIds ids = node_ids(cfg);
  uint32_t accept[16];
  const std::size_t n = hal::master_receive_ids(ids, accept);
  bo.accept_ids.assign(accept, accept + n);
  // The SDO answers of the boot and of commissioning (`rigdrive sdo`), whatever bus.canopen.boot.
  for (const hal::NodeRole r : hal::kNodeRoles) {
    bo.accept_ids.push_back(hal::cob_sdo_tx(hal::node_id(ids, r)));
  }
  // What the signal map's nodes send beyond the fixed layout: every TPDO of the plan, and the
  // heartbeat and EMCY of each of the rig's nodes (a second probe node, displacement_y).
  for (const hal::PdoLayout& p : signal_plan(cfg)) {
    if (p.transmit) bo.accept_ids.push_back(p.cob_base + hal::node_id(ids, p.role));
  }
  const hal::NodeSet roles = node_roles(cfg);
  for (const hal::NodeRole r : hal::kNodeRoles) {
    if (!roles.has(r)) continue;
    bo.accept_ids.push_back(hal::cob_heartbeat(hal::node_id(ids, r)));
    bo.accept_ids.push_back(hal::cob_emcy(hal::node_id(ids, r)));
  }
  std::string err;
  out.socket_bus = hal::SocketCanBus::open(bo, &err);
  if (!out.socket_bus) return err;
  out.bus = out.socket_bus.get();
  return std::nullopt;
}

}  // namespace rigdrive::daemon
