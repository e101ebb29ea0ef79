// Offline closed loop: a control::Controller as the torque source of the plant's offline runner
// (rigdrive-sim offline --controller ...), plus the issue-3 metrics. Separate library
// (rigdrive_closed_loop) so that rigdrive_control itself stays free of the plant.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/plant/metrics.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rigdrive::control::sim {

// Issue-3 metrics, sampled once per control period by the torque source.
class ClosedLoopMetrics {
 public:
  explicit ClosedLoopMetrics(double settle_s = 2.0, double torque_limit_nm = 0.1)
      : settle_s_(settle_s), limit_nm_(torque_limit_nm) {}
  void sample(double t_s, const StateVec& x, const ControlOutput& out, double dt_s);
  void finish(const Controller& c);
  // rms_speed_err_theta, rms_speed_err_alpha (rad/s, after settle_s), max_abs_u, rms_u (N m),
  // rms_du_dt (N m/s), torque_limit_fraction (share of periods after the first second with |u|
  // at the torque limit), theta_f_norm, theta_g_norm, fault_periods.
  [[nodiscard]] std::vector<plant::Metric> summary() const;

 private:
  static constexpr double kLimitFrom_s = 1.0;
  double settle_s_;
  double limit_nm_;
  long n_late_ = 0, n_du_ = 0, n_u_ = 0, faults_ = 0, n_after_1s_ = 0, n_at_limit_ = 0;
  double sum_th_ = 0.0, sum_al_ = 0.0, sum_du2_ = 0.0, sum_u2_ = 0.0, max_u_ = 0.0;
  bool has_prev_ = false;
  double prev_u_ = 0.0;
  double norm_f_ = 0.0, norm_g_ = 0.0;
};

// The --controller / --controller-set options of rigdrive-sim offline.
class OfflineControl {
 public:
  // Selects the controller by name (none|pid|afhinf|afhinf-literal|...). Error names the choices.
  [[nodiscard]] std::optional<std::string> select(std::string_view name);
  // Applies NAME=VALUE to the controller settings.
  [[nodiscard]] std::optional<std::string> set(std::string_view assignment);
  [[nodiscard]] bool active() const { return !name_.empty(); }
  // Builds the controller once all options are parsed. The open-loop controller "none" uses
  // open_loop_torque_nm (from --torque); period_s is set to the control period.
  [[nodiscard]] std::optional<std::string> build(double open_loop_torque_nm, double dt_control_s);
  // Emulates a loop that skips periods: each control period after the first is skipped with
  // probability p (0 <= p < 1; the controller is not stepped and the torque is held), drawn from
  // a fixed pseudo-random sequence of `seed`, so a run repeats exactly.
  [[nodiscard]] std::optional<std::string> set_skip_probability(double p);
  void set_skip_seed(uint64_t seed) { skip_seed_ = seed; }
  [[nodiscard]] long skipped_periods() const { return skipped_; }
  [[nodiscard]] double skip_probability() const { return skip_p_; }
  // Torque source for run_offline(); refers to *this, which must outlive the run.
  [[nodiscard]] plant::TorqueSource torque_source();
  // The issue-3 metrics (call after the run).
  [[nodiscard]] std::vector<plant::Metric> metrics();
  [[nodiscard]] const Controller* controller() const { return ctl_.get(); }
  [[nodiscard]] const ControllerSettings& settings() const { return settings_; }

 private:
  std::string name_;
  ControllerSettings settings_;
  bool settings_touched_ = false;
  std::unique_ptr<Controller> ctl_;
  ClosedLoopMetrics metrics_;
  double dt_s_ = 1e-3;
  double skip_p_ = 0.0;
  uint64_t skip_seed_ = 1;
  uint64_t skip_state_ = 0;
  long steps_ = 0, skipped_ = 0, held_periods_ = 0;
  double last_torque_nm_ = 0.0;
};

}  // namespace rigdrive::control::sim
