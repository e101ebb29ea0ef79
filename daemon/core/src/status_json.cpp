#include "rigdrive/daemon/status_json.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>

#include "rigdrive/common/state_index.hpp"
#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::daemon {

namespace {

nlohmann::json vec8(const std::array<double, 8>& v) {
  // JSON has no NaN: a non-finite value is shown as null (and is a fault anyway).
  nlohmann::json a = nlohmann::json::array();
  for (double d : v) a.push_back(std::isfinite(d) ? nlohmann::json(d) : nlohmann::json(nullptr));
  return a;
}

nlohmann::json fault_list(FaultMask m) {
  nlohmann::json a = nlohmann::json::array();
  for (int i = 0; i < kFaultBitCount; ++i) {
    const auto bit = static_cast<FaultBit>(1u << i);
    if (m & bit) a.push_back(std::string(fault_bit_name(bit)));
  }
  return a;
}
}  // namespace

nlohmann::json run_metrics(const Snapshot& s, int64_t period_ns) {
  // The definitions are common/run_stats.hpp's, the offline runner's too (docs/daemon.md).
  const common::ControlStats& c = s.control;
  return {
      {"running_s", static_cast<double>(s.running_cycles) * static_cast<double>(period_ns) * 1e-9},
      {"running_cycles", s.running_cycles},
      {"complete", s.metrics_complete},
      {"metrics_s", static_cast<double>(c.n_u) * static_cast<double>(period_ns) * 1e-9},
      {"rms_speed_err_theta", c.rms_speed_err_theta()},
      {"rms_speed_err_alpha", c.rms_speed_err_alpha()},
      {"max_abs_u", c.max_abs_u_nm},
      {"rms_u", c.rms_u()},
      {"rms_du_dt", c.rms_du_dt()},
      {"theta_f_norm", s.metrics_theta_f_norm},
      {"theta_g_norm", s.metrics_theta_g_norm},
      {"fault_periods", c.fault_periods},
      {"torque_limit_fraction", c.torque_limit_fraction()},
      {"rms_rho_m", s.radial.rms_rho_m()},
      {"rms_radial_dev_m", s.radial.rms_radial_dev_m()},
      {"max_rho_m", s.radial.max_rho_m},
      {"stick_slip_severity", s.bit_speed.severity()},
      {"stuck_fraction", s.bit_speed.stuck_fraction()},
      {"bit_speed_peak_ratio", s.bit_speed.peak_ratio()},
      {"bit_speed_mean_rad_s", s.bit_speed.mean_rad_s()},
      {"rms_torque_nm", s.bit_speed.rms_torque_nm()}};
}

nlohmann::json histogram_to_json(const DurationHistogram& h, bool with_bins) {
  nlohmann::json j{{"count", h.count()},
                   {"min_us", static_cast<double>(h.min_ns()) / 1000.0},
                   {"mean_us", h.mean_ns() / 1000.0},
                   {"max_us", static_cast<double>(h.max_ns()) / 1000.0},
                   {"p50_us", h.quantile_us(0.5)},
                   {"p99_us", h.quantile_us(0.99)},
                   {"p999_us", h.quantile_us(0.999)},
                   {"bucket_counts", coarse_buckets(h)}};
  if (with_bins) {
    // Sparse: [[low_us, count], ...] for the non-empty bins.
    nlohmann::json bins = nlohmann::json::array();
    for (int i = 0; i < DurationHistogram::kBins; ++i) {
      if (const uint64_t c = h.bin(i)) bins.push_back({DurationHistogram::bin_low_us(i), c});
    }
    j["bins"] = std::move(bins);
  }
  return j;
}

nlohmann::json timing_to_json(const LoopTiming& t) {
  return {{"cycles", t.cycles.load(std::memory_order_relaxed)},
          {"bucket_upper_us", kTimingBucketUpperUs},
          {"overruns", t.overruns.load(std::memory_order_relaxed)},
          {"missed_periods", t.missed_periods.load(std::memory_order_relaxed)},
          {"late_starts", t.late_starts.load(std::memory_order_relaxed)},
          {"lockstep", t.lockstep},
          {"wakeup_latency", histogram_to_json(t.wakeup_latency, false)},
          {"compute", histogram_to_json(t.compute, false)},
          {"cycle_to_rpdo", histogram_to_json(t.cycle_to_rpdo, false)},
          {"sync_to_rpdo", histogram_to_json(t.sync_to_rpdo, false)},
          {"samples_to_rpdo", histogram_to_json(t.samples_to_rpdo, false)}};
}

nlohmann::json rt_report_to_json(const RtConfig& cfg, const RtReport& r) {
  auto one = [](const RtSettingResult& s) {
    nlohmann::json j{{"requested", s.requested}, {"applied", s.applied}};
    if (s.requested && !s.applied) j["error"] = std::strerror(s.error);
    return j;
  };
  return {{"fifo_priority", cfg.fifo_priority},
          {"sched_fifo", one(r.fifo)},
          {"cpu", cfg.cpu},
          {"affinity", one(r.affinity)},
          {"mlockall", one(r.mlock)},
          {"all_applied", r.all_applied()}};
}

nlohmann::json status_json(const Snapshot& s, const LoopTiming& timing, const StatusContext& ctx) {
  // One node's health; heartbeat ages relative to `at_ns` (now, or the moment of the FAULT).
  auto node_json = [](const NodeHealth& n, int64_t at_ns) {
    nlohmann::json j{{"alive", n.alive},
                     {"pdo_missing_run", n.missing_run},
                     {"pdo_missing_run_max", n.missing_run_max},
                     {"pdo_missing_total", n.missing_total},
                     {"unchanged_run", n.unchanged_run},
                     {"stuck", n.stuck},
                     {"boot_ups", n.boot_ups},
                     {"emcys", n.emcys},
                     {"last_emcy_code", n.last_emcy_code}};
    if (n.nmt_state != 0xFF) {
      const auto st = hal::nmt_state_from_byte(n.nmt_state);
      j["nmt_state"] = st ? std::string(hal::to_string(*st)) : std::to_string(n.nmt_state);
    } else {
      j["nmt_state"] = nullptr;
    }
    j["heartbeat_age_ms"] =
        n.last_heartbeat_ns == 0
            ? nlohmann::json(nullptr)
            : nlohmann::json(static_cast<double>(at_ns - n.last_heartbeat_ns) * 1e-6);
    return j;
  };
  const bool in_fault = s.state == State::fault;
  nlohmann::json nodes = nlohmann::json::object();
  nlohmann::json fault_nodes = nlohmann::json::object();
  for (int i = 0; i < kNodeCount; ++i) {
    if (!ctx.nodes.has(static_cast<hal::NodeRole>(i))) continue;
    const std::string name(hal::to_string(static_cast<hal::NodeRole>(i)));
    nodes[name] = node_json(s.nodes[static_cast<std::size_t>(i)], ctx.now_ns);
    if (in_fault)
      fault_nodes[name] = node_json(s.fault_nodes[static_cast<std::size_t>(i)], s.fault_t_ns);
  }
  nlohmann::json t = timing_to_json(timing);
  t["period_us"] = ctx.period_ns / 1000;
  t["overrun_window_missed"] = s.overrun_window_missed;

  char sw[8], cw[8];
  std::snprintf(sw, sizeof sw, "0x%04x", s.statusword);
  std::snprintf(cw, sizeof cw, "0x%04x", s.controlword);
  nlohmann::json drive{
      {"statusword", sw}, {"controlword", cw}, {"torque_actual_nm", s.drive_torque_actual_nm}};
  drive["state"] = s.drive_state == 0xFF ? nlohmann::json(nullptr)
                                         : nlohmann::json(std::string(hal::cia402::to_string(
                                               static_cast<hal::cia402::State>(s.drive_state))));
  nlohmann::json out = {
      {"state", std::string(state_name(s.state))},
      {"armed", s.armed},
      {"fault",
       {{"active", in_fault},
        {"causes", fault_list(in_fault ? s.latched : 0)},
        {"first_cause", fault_list(in_fault ? s.first_cause : 0)},
        {"after_cycles", in_fault ? s.fault_after_cycles : 0},
        {"nodes", fault_nodes},
        {"age_s", in_fault ? static_cast<double>(ctx.now_ns - s.fault_t_ns) * 1e-9 : 0.0}}},
      {"x", vec8(s.x)},
      {"x_r", vec8(s.x_r)},
      {"e", vec8(s.e)},
      {"u_nm", s.torque_nm},
      {"u_raw_nm", s.torque_raw_nm},
      {"saturated", s.saturated},
      {"controller", ctx.controller},
      {"controller_fault", s.controller_fault},
      {"theta_f_norm", s.theta_f_norm},
      {"theta_g_norm", s.theta_g_norm},
      {"theta_in_bound", s.theta_in_bound},
      {"drive", drive},
      {"nodes", nodes},
      {"bus",
       {{"interface", ctx.interface},
        {"bitrate", ctx.bus_bitrate_bit_s > 0 ? nlohmann::json(ctx.bus_bitrate_bit_s) : nullptr},
        {"load_worst_case",
         ctx.bus_bitrate_bit_s > 0 ? nlohmann::json(ctx.bus_load_worst_case) : nullptr},
        {"frames_per_s", std::isfinite(s.bus_frames_per_s) ? nlohmann::json(s.bus_frames_per_s)
                                                           : nlohmann::json(nullptr)},
        {"load", std::isfinite(s.bus_load) ? nlohmann::json(s.bus_load) : nlohmann::json(nullptr)},
        {"state", std::string(hal::to_string(s.bus_state))},
        {"frames_in", s.bus.frames_in},
        {"frames_out", s.bus.frames_out},
        {"rejected", s.bus.rejected},
        {"dropped", s.bus.dropped},
        {"stale_pdos", s.stale_pdos},
        {"tx_would_block", s.bus.tx_would_block},
        {"errors", s.bus.errors},
        {"error_frames", s.bus.error_frames},
        {"decode_rejected", s.decode.rejected()},
        {"send_failures", s.send_failures},
        {"receive_errors", s.receive_errors}}},
      {"estimator",
       {{"displacement_missing", s.estimator.displacement_missing},
        {"encoder_missing", s.estimator.encoder_missing},
        {"drive_missing", s.estimator.drive_missing}}},
      {"timing", t},
      {"rt", ctx.rt},
      {"persistence", ctx.persistence},
      {"canopen", ctx.canopen},
      {"metrics", run_metrics(s, ctx.period_ns)},
      {"cycle", s.cycle},
      {"events_dropped", s.events_dropped},
      {"uptime_s", s.start_ns == 0 ? 0.0 : static_cast<double>(ctx.now_ns - s.start_ns) * 1e-9},
  };
  if (!ctx.nodes.has(hal::NodeRole::displacement)) {
    // No lateral motion is measured: nothing of rho is shown as if it were.
    for (const char* v : {"x", "x_r", "e"}) {
      for (const int i :
           std::array<int, 4>{state::kRho, state::kPhi, state::kRhoDot, state::kPhiDot})
        out[v][static_cast<std::size_t>(i)] = nullptr;
    }
    for (const char* k : {"rms_rho_m", "rms_radial_dev_m", "max_rho_m"}) out["metrics"].erase(k);
    out["estimator"].erase("displacement_missing");
  }
  if (!ctx.nodes.has(hal::NodeRole::encoder)) {
    // No stator encoder: theta and theta-dot are the drive's alpha standing in (estimator.hpp),
    // not a measurement, and are not shown as one.
    for (const char* v : {"x", "x_r", "e"}) {
      for (const int i : std::array<int, 2>{state::kTheta, state::kThetaDot})
        out[v][static_cast<std::size_t>(i)] = nullptr;
    }
    out["metrics"].erase("rms_speed_err_theta");
    out["estimator"].erase("encoder_missing");
  }
  return out;
}

std::string status_line(const Snapshot& s, hal::NodeSet nodes) {
  char rho[32] = "";
  if (nodes.has(hal::NodeRole::displacement))
    std::snprintf(rho, sizeof rho, " rho=%.5f m", s.x[state::kRho]);
  char theta[32] = "";
  if (nodes.has(hal::NodeRole::encoder))
    std::snprintf(theta, sizeof theta, " theta_dot=%.3f", s.x[state::kThetaDot]);
  char buf[192];
  std::snprintf(buf, sizeof buf, "%s%s%s%s alpha_dot=%.3f u=%.4f Nm",
                std::string(state_name(s.state)).c_str(), s.armed ? " armed" : "", rho, theta,
                s.x[state::kAlphaDot], s.torque_nm);
  std::string out = buf;
  if (s.state == State::fault) out += " fault=" + fault_names(s.latched);
  return out;
}

}  // namespace rigdrive::daemon
