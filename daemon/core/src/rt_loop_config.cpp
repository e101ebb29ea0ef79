#include "rigdrive/daemon/rt_loop_config.hpp"

#include <algorithm>
#include <cmath>

namespace rigdrive::daemon {

hal::NodeIds node_ids(const Config& cfg) {
  hal::NodeIds ids;
  ids.drive = static_cast<uint8_t>(cfg.bus.drive_node);
  ids.encoder = static_cast<uint8_t>(cfg.bus.encoder_node);
  ids.displacement = static_cast<uint8_t>(cfg.bus.displacement_node);
  ids.displacement_y = static_cast<uint8_t>(cfg.bus.displacement_y_node);
  return ids;
}

namespace {

estimator::EstimatorSettings estimator_settings(const Config& cfg) {
  using estimator::VelocityMethod;
  estimator::EstimatorSettings e;
  e.method = cfg.estimator.velocity_method == "derivative" ? VelocityMethod::derivative
                                                           : VelocityMethod::observer;
  e.period_s = cfg.loop.period_s();
  e.velocity_cutoff_hz = cfg.estimator.velocity_cutoff_hz;
  e.accel_noise_density = cfg.estimator.accel_noise_density;
  e.position_noise_m = cfg.estimator.position_noise_m;
  // The observer's lateral model is the rig's (docs/rigs.md).
  const rig::Params& m = cfg.rig.model;
  e.lateral = cfg.rig.lateral;
  e.stator_encoder = cfg.bus.signals.has(hal::Signal::stator_angle);
  e.model.mass_kg = m.m_kg + m.m_b_kg;
  e.model.k_r_n_per_m = m.K_r_n_per_m;
  e.model.k_t_n_per_m = m.K_t_n_per_m;
  e.model.rho0_m = m.rho0_m;
  e.model.unbalance_kg_m = m.m_b_kg * m.e_m;
  return e;
}
}  // namespace

RtLoopParams rt_loop_params(const Config& parsed) {
  Config cfg = parsed;  // a Config built in code has its rig-derived limits still open
  resolve_rig_limits(cfg);
  const int64_t period_ns = cfg.loop.period_ns;
  const double period_s = cfg.loop.period_s();
  RtLoopParams p;
  p.ids = node_ids(cfg);
  p.nodes = node_roles(cfg);
  p.signals = hal::SignalTable(cfg.bus.signals, signal_plan(cfg), p.ids, gear(cfg));
  p.period_ns = period_ns;
  p.collect_ns = static_cast<int64_t>(cfg.loop.collect_fraction * static_cast<double>(period_ns));
  p.late_start_ns =
      static_cast<int64_t>(cfg.loop.late_start_fraction * static_cast<double>(period_ns));
  p.lockstep = cfg.loop.lockstep;
  p.bus_bitrate_bit_s = cfg.bus.interface == kSimInterface ? 0 : cfg.bus.bitrate_bit_s;
  p.heartbeat_timeout_ns = int64_t{cfg.faults.heartbeat_timeout_ms} * 1'000'000;
  p.master_heartbeat_ns = int64_t{cfg.bus.master_heartbeat_ms} * 1'000'000;
  p.pdo_missing_cycles = static_cast<uint32_t>(cfg.faults.pdo_missing_cycles);
  p.overrun_limit = static_cast<uint64_t>(cfg.faults.overrun_limit);
  p.overrun_window_cycles = static_cast<std::size_t>(cfg.faults.overrun_window_cycles);
  p.torque_max_nm = cfg.limits.torque_max_nm;
  p.stop_ramp_nm_per_cycle = cfg.limits.stop_ramp_nm_per_s * 1e-9 * static_cast<double>(period_ns);
  p.rho_max_m = cfg.limits.rho_max_m;
  p.ref_rho_m = rig::reference_rho_m(cfg.rig);
  p.publish_every = std::max<uint64_t>(
      1, static_cast<uint64_t>(1e9 / (cfg.status.publish_hz * static_cast<double>(period_ns))));
  p.rt = cfg.rt;
  p.settle_s = cfg.metrics.settle_s;
  p.limit_from_s = 1.0;
  p.window_cycles = static_cast<uint64_t>(std::llround(cfg.metrics.window_s / period_s));
  p.estimator = estimator_settings(cfg);
  p.plausibility =
      PlausibilitySettings{cfg.faults.stuck_sensor_cycles, cfg.faults.stuck_min_speed_rad_s};
  p.safety =
      SafetyMachine::Params{cfg.loop.start_armed, int64_t{cfg.faults.enable_timeout_ms} * 1'000'000,
                            int64_t{cfg.faults.wait_nodes_timeout_ms} * 1'000'000,
                            std::max<int64_t>(200'000'000, 5 * period_ns)};
  return p;
}

// The boot of each node as bus.canopen configures it (hal/master/node_boot.hpp).
std::array<hal::NodeBootConfig, kNodeCount> boot_configs(const Config& cfg) {
  const CanopenConfig& co = cfg.bus.canopen;
  const hal::NodeIds ids = node_ids(cfg);
  std::array<hal::NodeBootConfig, kNodeCount> out{};
  auto u32 = [](const std::optional<int64_t>& v) {
    return v ? std::optional<uint32_t>(static_cast<uint32_t>(*v)) : std::nullopt;
  };
  const hal::PdoPlan plan = signal_plan(cfg);
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const CanopenNodeConfig& n = co.nodes[hal::index(r)];
    hal::NodeBootConfig& b = out[hal::index(r)];
    b.role = r;
    b.pdos = hal::pdos_of(plan, r);
    b.device_units = hal::device_units_of(cfg.bus.signals, r);
    b.node_id = hal::node_id(ids, r);
    b.device_type = u32(n.device_type);
    b.vendor_id = u32(n.vendor_id);
    b.product_code = u32(n.product_code);
    b.revision = u32(n.revision);
    const std::array<std::optional<uint32_t>*, 4> identity{&b.device_type, &b.vendor_id,
                                                           &b.product_code, &b.revision};
    for (std::size_t i = 0; i < identity.size(); ++i)
      b.identity_from[i] = identity[i]->has_value() ? "config" : "";
    // Every PDO the node's EDS has: those the map does not use are switched off at boot.
    const std::string path = eds_path(co, hal::index(r));
    if (!path.empty()) {
      const hal::EdsResult eds = hal::load_eds(path, hal::node_id(ids, r));
      if (const auto* e = std::get_if<hal::Eds>(&eds)) {
        b.tpdos = hal::eds_tpdo_count(*e);
        b.rpdos = hal::eds_rpdo_count(*e);
        for (const auto& w : n.sdo) {
          const hal::EdsEntry* entry = e->entry(w.index, w.sub);
          const auto size = entry ? hal::size_of(entry->data_type) : std::nullopt;
          b.writes.push_back({w.index, w.sub, static_cast<uint64_t>(w.value),
                              static_cast<uint8_t>(size.value_or(4))});
        }
        // The identity the config leaves out is the EDS's (its 0x1000 and 0x1018 defaults): the
        // device on the bus must be the one the EDS describes.
        const std::array<std::pair<uint16_t, uint8_t>, 4> objects{
            {{0x1000, 0}, {0x1018, 1}, {0x1018, 2}, {0x1018, 3}}};
        for (std::size_t i = 0; i < identity.size(); ++i) {
          if (identity[i]->has_value()) continue;
          const hal::EdsEntry* entry = e->entry(objects[i].first, objects[i].second);
          if (entry == nullptr || entry->value.empty()) continue;
          if (const auto v = hal::le_value(entry->value)) {
            *identity[i] = static_cast<uint32_t>(*v);
            b.identity_from[i] = "EDS";
          }
        }
      }
    }
    b.heartbeat_producer_ms = static_cast<uint16_t>(co.heartbeat_producer_ms);
    b.heartbeat_consumer_ms = static_cast<uint16_t>(co.heartbeat_consumer_ms);
    b.loop_period_ns = cfg.loop.period_ns;
    b.boot_up_timeout_ns = int64_t{co.boot_timeout_ms} * 1'000'000;
    b.sdo.timeout_ns = int64_t{co.sdo_timeout_ms} * 1'000'000;
  }
  return out;
}

std::optional<std::string> drive_unit_problem(const Config& cfg, const hal::BootResult& res) {
  if (res.max_torque_permille == 0) return "0x6072 max torque is 0";
  const double rated_nm = static_cast<double>(res.rated_torque_mnm) * 1e-3;
  const int max_permille = std::min<int>(res.max_torque_permille, 32767);
  const double drive_max_nm = rated_nm * max_permille / 1000.0;
  // The limit is the string's; the drive's maximum is the motor's, through the gearbox.
  const hal::Gear g = gear(cfg);
  const double string_max_nm = drive_max_nm * g.string_per_motor_torque();
  if (cfg.limits.torque_max_nm > string_max_nm * (1.0 + 1e-9)) {
    std::string through;
    if (g.ratio != 1.0 || g.efficiency != 1.0)
      through = " x gear " + std::to_string(g.ratio) + " x efficiency " +
                std::to_string(g.efficiency) + " = " + std::to_string(string_max_nm) +
                " N m on the string";
    return "rig torque_limit_nm " + std::to_string(cfg.limits.torque_max_nm) +
           " N m exceeds what the drive takes (0x6076 " + std::to_string(res.rated_torque_mnm) +
           " mN m x 0x6072 " + std::to_string(res.max_torque_permille) +
           " per mille = " + std::to_string(drive_max_nm) + " N m" + through + "): lower the limit";
  }
  return std::nullopt;
}

std::optional<std::string> controller_settings_from(const Config& cfg,
                                                    control::ControllerSettings& s) {
  s.rig = cfg.rig;
  for (const auto& [name, value] : cfg.controller.settings) {
    if (auto err = control::apply_setting(s, name, value)) return "settings." + name + ": " + *err;
  }
  s.period_s = cfg.loop.period_s();
  return std::nullopt;
}

}  // namespace rigdrive::daemon
