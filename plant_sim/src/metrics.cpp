#include "rigdrive/plant/metrics.hpp"

#include <algorithm>
#include <cmath>

namespace rigdrive::plant {

void RunMetrics::sample(const Plant& plant) {
  radial_.add(plant.state()[kRho]);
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
  stats_.add(w, u);
}

std::vector<Metric> StickSlipMetrics::summary() const {
  return {{"stick_slip_severity", severity()},    {"stuck_fraction", stuck_fraction()},
          {"bit_speed_peak_ratio", peak_ratio()}, {"bit_speed_mean_rad_s", mean_speed_rad_s()},
          {"rms_torque_nm", rms_torque_nm()},     {"stick_slip_window_start_s", t0_s_}};
}

double RunMetrics::rms_radial_dev_m() const {
  return radial_.rms_radial_dev_m();
}

double RunMetrics::rms_rho_m() const {
  return radial_.rms_rho_m();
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
