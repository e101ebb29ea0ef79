#include "rigdrive/daemon/rt_loop_config.hpp"

#include <algorithm>
#include <cmath>

namespace rigdrive::daemon {

namespace {
hal::NodeIds node_ids(const BusConfig& b) {
  hal::NodeIds ids;
  ids.drive = static_cast<uint8_t>(b.drive_node);
  ids.encoder = static_cast<uint8_t>(b.encoder_node);
  ids.displacement = static_cast<uint8_t>(b.displacement_node);
  return ids;
}

estimator::EstimatorSettings estimator_settings(const Config& cfg) {
  using estimator::VelocityMethod;
  estimator::EstimatorSettings e;
  e.method = cfg.estimator.velocity_method == "derivative" ? VelocityMethod::derivative
                                                           : VelocityMethod::observer;
  e.period_s = static_cast<double>(cfg.loop.period_ns) * 1e-9;
  e.velocity_cutoff_hz = cfg.estimator.velocity_cutoff_hz;
  e.accel_noise_density = cfg.estimator.accel_noise_density;
  e.position_noise_m = cfg.estimator.position_noise_m;
  // The observer's lateral model is the rig's (docs/rigs.md).
  const rig::Params& m = cfg.rig.model;
  e.lateral = cfg.rig.lateral;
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
  const double period_s = static_cast<double>(period_ns) * 1e-9;
  RtLoopParams p;
  p.ids = node_ids(cfg.bus);
  p.nodes = hal::NodeSet::for_rig(cfg.rig.lateral);
  p.period_ns = period_ns;
  p.collect_ns = static_cast<int64_t>(cfg.loop.collect_fraction * static_cast<double>(period_ns));
  p.late_start_ns =
      static_cast<int64_t>(cfg.loop.late_start_fraction * static_cast<double>(period_ns));
  p.heartbeat_timeout_ns = int64_t{cfg.faults.heartbeat_timeout_ms} * 1'000'000;
  p.master_heartbeat_ns = int64_t{cfg.bus.master_heartbeat_ms} * 1'000'000;
  p.pdo_missing_cycles = static_cast<uint32_t>(cfg.faults.pdo_missing_cycles);
  p.overrun_limit = static_cast<uint64_t>(cfg.faults.overrun_limit);
  p.overrun_window_cycles = static_cast<std::size_t>(cfg.faults.overrun_window_cycles);
  p.torque_max_nm = cfg.limits.torque_max_nm;
  p.stop_ramp_nm_per_cycle = cfg.limits.stop_ramp_nm_per_s * 1e-9 * static_cast<double>(period_ns);
  p.rho_max_m = cfg.limits.rho_max_m;
  p.publish_every = std::max<uint64_t>(
      1, static_cast<uint64_t>(1e9 / (cfg.status.publish_hz * static_cast<double>(period_ns))));
  p.rt = cfg.rt;
  p.settle_cycles = static_cast<uint64_t>(std::ceil(cfg.metrics.settle_s / period_s - 1e-9));
  p.limit_from_cycles = static_cast<uint64_t>(std::ceil(1.0 / period_s - 1e-9));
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

}  // namespace rigdrive::daemon
