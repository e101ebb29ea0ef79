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
  return {{"rms_radial_dev_m", rms_radial_dev_m()},
          {"rms_rho_m", rms_rho_m()},
          {"max_rho_m", max_rho_m()},
          {"contact_fraction", contact_fraction()},
          {"impacts", static_cast<double>(impacts()), true},
          {"energy_balance_rel", energy_balance_rel()},
          {"sim_seconds", sim_seconds()},
          {"wall_seconds", wall_seconds()}};
}

}  // namespace rigdrive::plant
