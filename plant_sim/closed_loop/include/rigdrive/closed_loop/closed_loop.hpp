// Offline closed loop: a control::Controller as the torque source of the plant's offline runner,
// and the metrics of such a run. Its own library (rigdrive_closed_loop) above both control and
// the plant, so that neither knows the other.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "rigdrive/common/run_stats.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/plant/metrics.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rigdrive::closed_loop {

// Controller metrics of a closed-loop run, sampled once per control period by the torque source.
class ClosedLoopMetrics {
 public:
  explicit ClosedLoopMetrics(double settle_s = 2.0, double torque_limit_nm = 0.1)
      : stats_{settle_s, 1.0, torque_limit_nm} {}
  void sample(double t_s, const control::StateVec& x, const control::ControlOutput& out,
              double dt_s);
  void finish(const control::Controller& c);
  // rms_speed_err_theta, rms_speed_err_alpha (rad/s, after settle_s), max_abs_u, rms_u (N m),
  // rms_du_dt (N m/s), torque_limit_fraction (share of periods after the first second with |u|
  // at the torque limit), theta_f_norm, theta_g_norm, fault_periods: common::ControlStats.
  [[nodiscard]] std::vector<plant::Metric> summary() const;

 private:
  common::ControlStats stats_;  // the definitions (common/run_stats.hpp), the daemon's too
  double norm_f_ = 0.0, norm_g_ = 0.0;
};

// A controller closing the loop around the plant's offline runner at one control period.
class ClosedLoop {
 public:
  // The metrics settle after settle_s; the torque limit is the controller's.
  ClosedLoop(std::unique_ptr<control::Controller> controller, double torque_limit_nm,
             double dt_control_s, double settle_s = 2.0);
  // Emulates a loop that skips periods: each control period after the first is skipped with
  // probability p (0 <= p < 1; the controller is not stepped and the torque is held), drawn from
  // a fixed pseudo-random sequence of `seed`, so a run repeats exactly.
  void set_skips(double probability, uint64_t seed);
  [[nodiscard]] long skipped_periods() const { return skipped_; }
  // Torque source for plant::run_offline(); refers to *this, which must outlive the run.
  [[nodiscard]] plant::TorqueSource torque_source();
  // The controller metrics (call after the run).
  [[nodiscard]] std::vector<plant::Metric> metrics();
  [[nodiscard]] const control::Controller& controller() const { return *ctl_; }

 private:
  std::unique_ptr<control::Controller> ctl_;
  ClosedLoopMetrics metrics_;
  double dt_s_;
  double skip_p_ = 0.0;
  uint64_t skip_seed_ = 1;
  uint64_t skip_state_ = 0;
  long steps_ = 0, skipped_ = 0, held_periods_ = 0;
  double last_torque_nm_ = 0.0;
};

}  // namespace rigdrive::closed_loop
