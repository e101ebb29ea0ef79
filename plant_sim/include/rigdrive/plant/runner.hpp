#pragma once
// The offline (no bus) runner: steps a Plant period by period, sampling a torque source once per
// control period with zero-order hold. Open loop uses constant_torque(); closed-loop runs plug a
// controller in as the torque source and reuse the same loop, CSV and metrics.

#include <functional>
#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "rigdrive/plant/metrics.hpp"
#include "rigdrive/plant/plant.hpp"

namespace rigdrive::plant {

// (t_s, x) -> motor torque [N*m], called at the start of each control period.
using TorqueSource = std::function<double(double t_s, const State& x)>;
[[nodiscard]] TorqueSource constant_torque(double torque_nm);

// A parameter change at simulated time t_s (--set-at T:NAME=VALUE), applied at the start of the
// first control period that begins at or after t_s.
struct TimedParam {
  double t_s = 0.0;
  std::string name;
  double value = 0.0;
};
// Parses "T:NAME=VALUE"; the error names what is wrong (checked against a copy of p).
[[nodiscard]] std::optional<std::string> parse_timed_param(std::string_view text, const Params& p,
                                                           TimedParam& out);

struct RunOptions {
  double duration_s = 20.0;
  double dt_control_s = 1e-3;
  double ref_rho_m = 0.019;  // the rig's reference radius (rms_radial_dev_m; 0 without lateral)
};

// One control period: state and contact at its start t_s, and the torque held over it.
struct Sample {
  double t_s = 0.0;
  State x = State::Zero();
  double u_nm = 0.0;
  ContactInfo contact;
  double bit_torque_nm = 0.0;  // T_b at t_s, sign of theta_dot (acts as -T_b on theta); 0: no bit
};
using SampleSink = std::function<void(const Sample&)>;

struct RunResult {
  Status status;
  RunMetrics metrics;
  long periods = 0;
};

// Runs until duration_s (or the first error, reported in status with the metrics so far).
// param_changes: in any order (--set-at).
[[nodiscard]] RunResult run_offline(Plant& plant, const RunOptions& options,
                                    const TorqueSource& torque, const SampleSink& sink = {},
                                    const std::vector<TimedParam>& param_changes = {});

// CSV with the documented header (docs/model.md), one row per control period, SI units; values in
// their shortest exact (round-trip) decimal form.
[[nodiscard]] std::string_view csv_header();
void write_csv_row(std::ostream& out, const Sample& s);

}  // namespace rigdrive::plant
