#include "rigdrive/plant/bit_rock.hpp"

#include <algorithm>
#include <cmath>

namespace rigdrive::plant {

double bit_slip_torque_nm(const Params& p, double w) {
  const double mu = p.bit_mu_coulomb +
                    (p.bit_mu_static - p.bit_mu_coulomb) * std::exp(-p.bit_gamma_s_per_rad * w);
  return p.bit_wob_n * p.bit_radius_m * mu;
}

double bit_static_torque_nm(const Params& p) {
  return p.bit_wob_n * p.bit_radius_m * p.bit_mu_static;
}

BitTorque bit_torque(const Params& p, double theta_dot, double net_torque_nm) {
  if (!(p.bit_wob_n > 0.0)) return {};
  if (std::abs(theta_dot) <= p.bit_stick_band_rad_s) {
    const double ts = bit_static_torque_nm(p);
    // Holds whatever is applied inside the static band; beyond it the bit breaks away with the
    // static torque (continuous with the slip law at the band edge to O(gamma_b band)).
    return {std::clamp(net_torque_nm, -ts, ts), std::abs(net_torque_nm) <= ts};
  }
  return {std::copysign(bit_slip_torque_nm(p, std::abs(theta_dot)), theta_dot), false};
}

}  // namespace rigdrive::plant
