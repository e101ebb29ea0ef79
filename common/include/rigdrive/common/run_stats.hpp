// The run metrics of a closed loop, defined once: allocation-free accumulators fed once per
// control step, read by the offline runner (plant_sim: on the simulated truth), rigdrived (on its
// estimate, in the RT loop) and its status. docs/daemon.md "Run metrics" lists each metric.
//
//   ControlStats   rms_speed_err_theta, rms_speed_err_alpha  rms of x - x_r of θ̇, α̇ from settle_s
//                  max_abs_u, rms_u                           the commanded torque
//                  rms_du_dt                                  its rate between steps
//                  torque_limit_fraction                      share of steps from limit_from_s at
//                                                             the torque limit
//                  fault_periods                              steps with a controller fault
//   RadialStats    rms_rho_m, rms_radial_dev_m, max_rho_m     ρ, and ρ against the rig's reference
//   BitSpeedStats  stick_slip_severity  (max − min) / (2 mean) of θ̇; 0 steady, 1 the bit stops
//                  stuck_fraction       share of samples with |θ̇| <= stuck_speed_rad_s
//                  bit_speed_peak_ratio max / mean;  bit_speed_mean_rad_s;  rms_torque_nm
//                  (NaN with no sample, or a mean speed that is not positive)
// Plain data (trivially copyable: the daemon publishes them through a seqlock).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace rigdrive::common {

[[nodiscard]] inline double rms_of(double sum_sq, uint64_t n) noexcept {
  return n > 0 ? std::sqrt(sum_sq / static_cast<double>(n)) : 0.0;
}

struct ControlStats {
  double settle_s = 2.0;         // speed errors count from this controller time on
  double limit_from_s = 1.0;     // torque_limit_fraction counts from this time on
  double torque_limit_nm = 0.1;  // |u| at this (to 1e-9) is at the limit

  uint64_t n_u = 0, n_du = 0, n_speed = 0, n_after_limit_from = 0, n_at_limit = 0;
  uint64_t fault_periods = 0;
  double sum_u_sq = 0.0, max_abs_u_nm = 0.0, sum_du_dt_sq = 0.0;
  double sum_e_theta_dot_sq = 0.0, sum_e_alpha_dot_sq = 0.0;
  bool has_prev = false;
  double prev_u_nm = 0.0;

  // One control step at controller time t_s, dt_s after the previous one (its torque held that
  // long), torque u_nm, speed errors x - x_r of θ̇ and α̇.
  void add(double t_s, double dt_s, double u_nm, double e_theta_dot, double e_alpha_dot,
           bool fault) noexcept {
    max_abs_u_nm = std::max(max_abs_u_nm, std::abs(u_nm));
    sum_u_sq += u_nm * u_nm;
    ++n_u;
    if (fault) ++fault_periods;
    if (t_s >= limit_from_s) {
      ++n_after_limit_from;
      if (std::abs(u_nm) >= torque_limit_nm * (1.0 - 1e-9)) ++n_at_limit;
    }
    if (has_prev && dt_s > 0.0) {
      const double du = (u_nm - prev_u_nm) / dt_s;
      sum_du_dt_sq += du * du;
      ++n_du;
    }
    has_prev = true;
    prev_u_nm = u_nm;
    if (t_s >= settle_s) {
      sum_e_theta_dot_sq += e_theta_dot * e_theta_dot;
      sum_e_alpha_dot_sq += e_alpha_dot * e_alpha_dot;
      ++n_speed;
    }
  }
  [[nodiscard]] double rms_speed_err_theta() const noexcept {
    return rms_of(sum_e_theta_dot_sq, n_speed);
  }
  [[nodiscard]] double rms_speed_err_alpha() const noexcept {
    return rms_of(sum_e_alpha_dot_sq, n_speed);
  }
  [[nodiscard]] double rms_u() const noexcept { return rms_of(sum_u_sq, n_u); }
  [[nodiscard]] double rms_du_dt() const noexcept { return rms_of(sum_du_dt_sq, n_du); }
  [[nodiscard]] double torque_limit_fraction() const noexcept {
    return n_after_limit_from > 0
               ? static_cast<double>(n_at_limit) / static_cast<double>(n_after_limit_from)
               : 0.0;
  }
};

struct RadialStats {
  double ref_rho_m = 0.019;  // the rig's reference radius
  uint64_t n = 0;
  double sum_rho_sq = 0.0, sum_dev_sq = 0.0, max_rho_m = 0.0;

  void add(double rho_m) noexcept {
    const double dev = rho_m - ref_rho_m;
    ++n;
    sum_dev_sq += dev * dev;
    sum_rho_sq += rho_m * rho_m;
    max_rho_m = std::max(max_rho_m, rho_m);
  }
  [[nodiscard]] double rms_rho_m() const noexcept { return rms_of(sum_rho_sq, n); }
  [[nodiscard]] double rms_radial_dev_m() const noexcept { return rms_of(sum_dev_sq, n); }
};

struct BitSpeedStats {
  static constexpr double kStuckSpeedRadS = 0.01;
  double stuck_speed_rad_s = kStuckSpeedRadS;  // |θ̇| at or below this is stuck

  uint64_t n = 0;
  uint64_t n_stuck = 0;
  double sum_rad_s = 0.0;
  double min_rad_s = std::numeric_limits<double>::infinity();
  double max_rad_s = -std::numeric_limits<double>::infinity();
  double sum_torque_sq = 0.0;

  void add(double theta_dot_rad_s, double torque_nm) noexcept {
    ++n;
    if (std::abs(theta_dot_rad_s) <= stuck_speed_rad_s) ++n_stuck;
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

}  // namespace rigdrive::common
