#include "rigdrive/plant/metrics.hpp"

#include <algorithm>
#include <cmath>

namespace rigdrive::plant {

void RunMetrics::sample(const Plant& plant) {
  const double rho = plant.state()[kRho];
  const double dev = rho - rho_ref_m_;
  ++n_;
  sum_dev2_ += dev * dev;
  sum_rho2_ += rho * rho;
  max_rho_m_ = std::max(max_rho_m_, rho);
  const double e = plant.energy_j();
  max_abs_energy_j_ = std::max(max_abs_energy_j_, std::abs(e));
  const double residual = e - plant.initial_energy_j() - plant.work().total_j();
  max_abs_residual_j_ = std::max(max_abs_residual_j_, std::abs(residual));
  contact_time_s_ = plant.stats().contact_time_s;
  impacts_ = plant.stats().impacts;
  sim_s_ = plant.time_s();
  // the torque held over the period that ended at this sample
  stick_slip_.add(plant.time_s(), plant.state()[kThetaDot], plant.last_torque_nm());
}

void StickSlipMetrics::add(double t_s, double w, double u) {
  if (t_s < t0_s_) return;
  if (n_ == 0) {
    max_w_ = w;
    min_w_ = w;
  }
  ++n_;
  sum_w_ += w;
  max_w_ = std::max(max_w_, w);
  min_w_ = std::min(min_w_, w);
  if (std::abs(w) <= stuck_speed_) ++stuck_;
  sum_u2_ += u * u;
}

double StickSlipMetrics::mean_speed_rad_s() const {
  return n_ > 0 ? sum_w_ / static_cast<double>(n_) : std::nan("");
}

double StickSlipMetrics::severity() const {
  const double mean = mean_speed_rad_s();
  return n_ > 0 && mean != 0.0 ? (max_w_ - min_w_) / (2.0 * mean) : std::nan("");
}

double StickSlipMetrics::stuck_fraction() const {
  return n_ > 0 ? static_cast<double>(stuck_) / static_cast<double>(n_) : std::nan("");
}

double StickSlipMetrics::peak_ratio() const {
  const double mean = mean_speed_rad_s();
  return n_ > 0 && mean != 0.0 ? max_w_ / mean : std::nan("");
}

double StickSlipMetrics::rms_torque_nm() const {
  return n_ > 0 ? std::sqrt(sum_u2_ / static_cast<double>(n_)) : std::nan("");
}

std::vector<Metric> StickSlipMetrics::summary() const {
  return {{"stick_slip_severity", severity()},    {"stuck_fraction", stuck_fraction()},
          {"bit_speed_peak_ratio", peak_ratio()}, {"bit_speed_mean_rad_s", mean_speed_rad_s()},
          {"rms_torque_nm", rms_torque_nm()},     {"stick_slip_window_start_s", t0_s_}};
}

double RunMetrics::rms_radial_dev_m() const {
  return n_ > 0 ? std::sqrt(sum_dev2_ / static_cast<double>(n_)) : 0.0;
}

double RunMetrics::rms_rho_m() const {
  return n_ > 0 ? std::sqrt(sum_rho2_ / static_cast<double>(n_)) : 0.0;
}

double RunMetrics::contact_fraction() const {
  // (the sum of sub-step lengths can exceed the elapsed time by rounding)
  return sim_s_ > 0.0 ? std::min(1.0, contact_time_s_ / sim_s_) : 0.0;
}

double RunMetrics::energy_balance_rel() const {
  return max_abs_energy_j_ > 0.0 ? max_abs_residual_j_ / max_abs_energy_j_ : 0.0;
}

std::vector<Metric> RunMetrics::summary() const {
  std::vector<Metric> m{{"rms_radial_dev_m", rms_radial_dev_m()},
                        {"rms_rho_m", rms_rho_m()},
                        {"max_rho_m", max_rho_m()},
                        {"contact_fraction", contact_fraction()},
                        {"impacts", static_cast<double>(impacts()), true},
                        {"energy_balance_rel", energy_balance_rel()},
                        {"sim_seconds", sim_seconds()},
                        {"wall_seconds", wall_seconds()}};
  for (auto& s : stick_slip_.summary()) m.push_back(std::move(s));
  return m;
}

}  // namespace rigdrive::plant
