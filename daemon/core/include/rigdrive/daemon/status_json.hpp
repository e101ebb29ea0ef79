// The `status` reply and the run metrics, built on the non-RT thread from the RT snapshot.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "rigdrive/daemon/rt_loop.hpp"

namespace rigdrive::daemon {

struct StatusContext {
  std::string interface;
  std::string controller;
  int64_t period_ns = 0;
  int64_t now_ns = 0;          // CLOCK_MONOTONIC, for ages and uptime
  nlohmann::json rt;           // rt_report_to_json
  nlohmann::json persistence;  // restore result, last save
};

// Metrics of the RUNNING cycles so far: rms of the tracking errors, |u| max/rms.
nlohmann::json run_metrics(const Snapshot& s, int64_t period_ns);
nlohmann::json status_json(const Snapshot& s, const LoopTiming& timing, const StatusContext& ctx);
// One line for sd_notify STATUS= and the log.
std::string status_line(const Snapshot& s);

}  // namespace rigdrive::daemon
