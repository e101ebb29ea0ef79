// Stick-slip metrics of the bit speed θ̇, online in constant memory: the definitions of the
// offline metrics (plant_sim StickSlipMetrics, docs/stick-slip.md) over the daemon's metrics
// window from metrics.settle_s on, on the estimate.
//   stick_slip_severity  = (max − min) / (2·mean)    0 steady; 1 the bit stops at the minimum
//   stuck_fraction       = share of samples with |θ̇| ≤ kStuckSpeedRadS
//   bit_speed_peak_ratio = max / mean
//   rms_torque_nm        = rms of the commanded torque over the same samples
// NaN (JSON null) when there is no sample yet or the mean speed is not positive.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace rigdrive::daemon {

struct BitSpeedStats {
  static constexpr double kStuckSpeedRadS = 0.01;  // as the offline metrics

  uint64_t n = 0;
  uint64_t n_stuck = 0;
  double sum_rad_s = 0.0;
  double min_rad_s = std::numeric_limits<double>::infinity();
  double max_rad_s = -std::numeric_limits<double>::infinity();
  double sum_torque_sq = 0.0;

  void add(double theta_dot_rad_s, double torque_nm) noexcept {
    ++n;
    if (std::abs(theta_dot_rad_s) <= kStuckSpeedRadS) ++n_stuck;
    sum_rad_s += theta_dot_rad_s;
    min_rad_s = std::min(min_rad_s, theta_dot_rad_s);
    max_rad_s = std::max(max_rad_s, theta_dot_rad_s);
    sum_torque_sq += torque_nm * torque_nm;
  }
  [[nodiscard]] double mean_rad_s() const noexcept {
    return n > 0 ? sum_rad_s / static_cast<double>(n) : std::nan("");
  }
  [[nodiscard]] double severity() const noexcept {
    const double m = mean_rad_s();
    return m > 0.0 ? (max_rad_s - min_rad_s) / (2.0 * m) : std::nan("");
  }
  [[nodiscard]] double peak_ratio() const noexcept {
    const double m = mean_rad_s();
    return m > 0.0 ? max_rad_s / m : std::nan("");
  }
  [[nodiscard]] double stuck_fraction() const noexcept {
    return n > 0 ? static_cast<double>(n_stuck) / static_cast<double>(n) : std::nan("");
  }
  [[nodiscard]] double rms_torque_nm() const noexcept {
    return n > 0 ? std::sqrt(sum_torque_sq / static_cast<double>(n)) : std::nan("");
  }
};

}  // namespace rigdrive::daemon
