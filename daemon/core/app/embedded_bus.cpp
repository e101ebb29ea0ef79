#include "embedded_bus.hpp"

#include <algorithm>
#include <array>
#include <variant>

#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::daemon {

std::optional<std::string> sim_config_from(const Config& cfg, plant::BusSimConfig& b) {
  const SimConfig& s = cfg.bus.sim;
  b.lockstep = s.lockstep;
  b.period_ns = cfg.loop.period_ns;
  b.realtime_step_ns = int64_t{s.realtime_step_us} * 1000;
  b.hold_until_enabled = s.hold_until_enabled;
  // The simulated rig: bus.sim.rig, else the one the controller designs from.
  const rig::Rig& truth = s.rig ? *s.rig : cfg.rig;
  b.params = rig::plant_params(truth);
  b.x0 = plant::initial_state(truth);
  if (s.x0) {
    for (int i = 0; i < 8; ++i) b.x0[i] = (*s.x0)[static_cast<std::size_t>(i)];
    if (truth.lateral && !((*s.x0)[0] > 0.0))
      return "bus.sim.x0: rho (element 0) must be > 0 on a rig with lateral motion";
    if (!truth.lateral && (*s.x0)[0] != 0.0)
      return "bus.sim.x0: rho (element 0) must be 0 on a rig with lateral: false";
  }
  for (const auto& [name, value] : s.params) {
    if (auto e = plant::set_param(b.params, name, value))
      return "bus.sim.params." + name + ": " + *e;
  }
  for (const auto& [name, value] : s.sensors) {
    if (auto e = plant::set_sensor(b.nodes.sensors, name, value))
      return "bus.sim.sensors." + name + ": " + *e;
  }
  b.nodes.ids = node_ids(cfg);
  b.nodes.seed = static_cast<uint64_t>(s.seed);
  // The simulator's nodes are the simulated rig's: the daemon's rig must expect the same.
  if (truth.lateral != cfg.rig.lateral)
    return std::string("bus.sim.rig: lateral is ") + (truth.lateral ? "true" : "false") +
           " but the rig's is " + (cfg.rig.lateral ? "true" : "false") +
           ": the simulator would have other nodes than the daemon expects";
  b.nodes.nodes = node_roles(cfg);  // the lateral flags agree (above)
  // The simulated devices are the ones the signal map describes, behind the simulated rig's
  // gearbox. Without the boot they send the fixed layout: only the rigdrive presets match it.
  b.nodes.signals = cfg.bus.signals;
  b.nodes.gear = hal::Gear{truth.gear_ratio, truth.gear_efficiency};
  // A rig without a stator encoder is the fixed layout less the encoder node.
  hal::SignalMap fixed = hal::rigdrive_signal_map(cfg.rig.lateral);
  if (!cfg.bus.signals.has(hal::Signal::stator_angle))
    (void)hal::apply_preset(fixed, hal::NodeRole::encoder, "none");
  if (!cfg.bus.canopen.boot && !(cfg.bus.signals == fixed))
    return "bus.signals: the embedded simulator's nodes without bus.canopen.boot send the fixed "
           "layout (the rigdrive presets, or encoder \"none\"); other devices need "
           "bus.canopen.boot";
  // The emulated drive's RPDO watchdog (wall clock) must allow for the loop period; in lock-step
  // rig time stands still while the loop is held up, so a loaded host must not trip it (1 s, as
  // the vcan tests give `rigdrive-sim run --rpdo-timeout-ms`).
  b.nodes.rpdo_timeout_ns =
      std::max<int64_t>(s.lockstep ? 1'000'000'000 : 50'000'000, 3 * cfg.loop.period_ns);
  // bus.canopen.boot: the simulated nodes are CANopen slaves built from the configured EDS files
  // (checked by load_config_file), so the boot has vendor defaults to change.
  if (cfg.bus.canopen.boot) {
    std::array<hal::Eds, hal::kNodeRoleCount> eds;
    for (const hal::NodeRole r : hal::kNodeRoles) {
      if (!b.nodes.nodes.has(r)) continue;
      hal::EdsResult res =
          hal::load_eds(eds_path(cfg.bus.canopen, hal::index(r)), hal::node_id(b.nodes.ids, r));
      if (const auto* err = std::get_if<hal::EdsError>(&res)) {
        return "bus.canopen.nodes." + std::string(hal::to_string(r)) + ".eds: " + err->describe();
      }
      eds[hal::index(r)] = std::move(std::get<hal::Eds>(res));
    }
    if (s.drive_rated_torque_nm > 0.0) {
      if (auto e = plant::nodes::rate_drive(eds[hal::index(hal::NodeRole::drive)],
                                            s.drive_rated_torque_nm))
        return "bus.sim.drive_rated_torque_nm: " + *e;
    }
    b.nodes.eds = std::move(eds);
  }
  if (auto e = plant::validate(b)) return "bus.sim: " + *e;
  return std::nullopt;
}

plant::EmbeddedRig::Placement rig_placement(const Config& cfg) {
  plant::EmbeddedRig::Placement p;
  if (!cfg.bus.sim.lockstep) return p;
  constexpr int kFifoMax = 99;  // sched_get_priority_max(SCHED_FIFO) on Linux
  if (cfg.rt.fifo_priority > 0) p.fifo_priority = std::min(cfg.rt.fifo_priority + 1, kFifoMax);
  p.cpu = cfg.rt.cpu;
  return p;
}

}  // namespace rigdrive::daemon
