#pragma once
// Run metrics of the plant (docs/model.md), accumulated once per control period from a Plant.
// Reused by the offline runner and the bus simulator; other areas append their own Metric entries.

#include <string>
#include <vector>

#include "rigdrive/common/run_stats.hpp"
#include "rigdrive/plant/plant.hpp"

namespace rigdrive::plant {

struct Metric {
  std::string name;  // e.g. "rms_rho_m" (unit in the name)
  double value = 0.0;
  bool is_count = false;  // an integer count (written as an integer in JSON)
};

// Torsional (stick-slip) metrics of the bit speed theta_dot over a window after the transient
// (docs/stick-slip.md), from samples at a fixed period (common::BitSpeedStats defines them):
//   stick_slip_severity  = (max - min) / (2 mean) of theta_dot   (0: steady; 1: stops at the
//                          bottom of a symmetric swing; NaN if the mean is 0)
//   stuck_fraction       = fraction of samples with |theta_dot| <= stuck_speed_rad_s
//   bit_speed_peak_ratio = max / mean of theta_dot
//   rms_torque_nm        = RMS of the motor torque
class StickSlipMetrics {
 public:
  explicit StickSlipMetrics(double window_start_s = 2.0,
                            double stuck_speed_rad_s = common::BitSpeedStats::kStuckSpeedRadS)
      : t0_s_(window_start_s) {
    stats_.stuck_speed_rad_s = stuck_speed_rad_s;
  }
  void add(double t_s, double theta_dot_rad_s, double torque_nm);
  [[nodiscard]] long samples() const { return static_cast<long>(stats_.n); }
  [[nodiscard]] double mean_speed_rad_s() const { return stats_.mean_rad_s(); }
  [[nodiscard]] double severity() const { return stats_.severity(); }
  [[nodiscard]] double stuck_fraction() const { return stats_.stuck_fraction(); }
  [[nodiscard]] double peak_ratio() const { return stats_.peak_ratio(); }
  [[nodiscard]] double rms_torque_nm() const { return stats_.rms_torque_nm(); }
  [[nodiscard]] double window_start_s() const { return t0_s_; }
  [[nodiscard]] std::vector<Metric> summary() const;

 private:
  double t0_s_;
  common::BitSpeedStats stats_;  // the definitions (common/run_stats.hpp)
};

class RunMetrics {
 public:
  explicit RunMetrics(double rho_ref_m = 0.019, double window_start_s = 2.0)
      : stick_slip_(window_start_s) {
    radial_.ref_rho_m = rho_ref_m;
  }

  // Call once per control period (and once at t = 0) with the plant after advance().
  void sample(const Plant& plant);
  void set_wall_seconds(double wall_s) { wall_s_ = wall_s; }

  [[nodiscard]] double rms_radial_dev_m() const;  // RMS of rho - rho_ref
  [[nodiscard]] double rms_rho_m() const;         // RMS distance from the centre
  [[nodiscard]] double max_rho_m() const { return radial_.max_rho_m; }
  [[nodiscard]] double contact_fraction() const;  // time in contact / simulated time
  [[nodiscard]] long impacts() const { return impacts_; }
  // max_t |E(t) - E(0) - W(t)| / max_t |E(t)|, W = work of torque, friction, damping, disturbance
  [[nodiscard]] double energy_balance_rel() const;
  [[nodiscard]] double sim_seconds() const { return sim_s_; }
  [[nodiscard]] double wall_seconds() const { return wall_s_; }
  [[nodiscard]] long samples() const { return static_cast<long>(radial_.n); }
  [[nodiscard]] const StickSlipMetrics& stick_slip() const { return stick_slip_; }

  // The plant metrics in their documented order (the stick-slip ones last).
  [[nodiscard]] std::vector<Metric> summary() const;

 private:
  common::RadialStats radial_;  // the definitions (common/run_stats.hpp)
  double max_abs_energy_j_ = 0.0;
  double max_abs_residual_j_ = 0.0;
  double contact_time_s_ = 0.0;
  long impacts_ = 0;
  double sim_s_ = 0.0;
  double wall_s_ = 0.0;
  StickSlipMetrics stick_slip_;
};

}  // namespace rigdrive::plant
