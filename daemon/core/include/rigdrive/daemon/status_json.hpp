// The `status` reply and the run metrics, built on the non-RT thread from the RT snapshot.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "rigdrive/daemon/rt_loop.hpp"

namespace rigdrive::daemon {

struct StatusContext {
  std::string interface;
  int bus_bitrate_bit_s = 0;       // 0: no bit rate (the embedded simulator bus)
  double bus_load_worst_case = 0;  // of the configured cycle (hal/codec/bus_budget.hpp)
  std::string controller;
  int64_t period_ns = 0;
  int64_t now_ns = 0;          // CLOCK_MONOTONIC, for ages and uptime
  nlohmann::json rt;           // rt_report_to_json
  nlohmann::json persistence;  // restore result, last save
  nlohmann::json canopen;      // bus.canopen.boot: each node's boot state (null when off)
  // The rig's node roles; without lateral motion (no displacement node) the status shows no rho:
  // the lateral entries of x, x_r and e are null, and the rho metrics and node are left out.
  hal::NodeSet nodes{};
};

// Summary of the loop timing: min/mean/max/p50/p99/p99.9 of each histogram, counters.
nlohmann::json timing_to_json(const LoopTiming& t);
nlohmann::json histogram_to_json(const DurationHistogram& h, bool with_bins);
// What was requested of the RT settings and what was applied.
nlohmann::json rt_report_to_json(const RtConfig& cfg, const RtReport& report);

// Metrics of the RUNNING cycles so far: rms of the tracking errors, |u| max/rms.
nlohmann::json run_metrics(const Snapshot& s, int64_t period_ns);
nlohmann::json status_json(const Snapshot& s, const LoopTiming& timing, const StatusContext& ctx);
// One line for sd_notify STATUS= and the log: rho only with probes, theta_dot only with a stator
// encoder (nodes: the rig's roles).
std::string status_line(const Snapshot& s, hal::NodeSet nodes = {});

}  // namespace rigdrive::daemon
