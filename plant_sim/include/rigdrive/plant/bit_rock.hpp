#pragma once
// Bit-rock torque on the bit end of the string (the stator angle theta): velocity-weakening
// friction with a Karnopp stick band (Navarro-Lopez & Cortes 2007; docs/stick-slip.md).
//
//   slipping (|theta_dot| > band): T_b = W R_b [mu_c + (mu_s - mu_c) exp(-gamma_b |theta_dot|)]
//                                        sign(theta_dot)
//   stuck    (|theta_dot| <= band): T_b = the net torque on theta, up to W R_b mu_s
//
// T_b opposes the motion: the generalised force on theta is -T_b, its power -T_b theta_dot.

#include "rigdrive/plant/params.hpp"

namespace rigdrive::plant {

struct BitTorque {
  double torque_nm = 0.0;  // T_b (the bit's reaction is -T_b on theta)
  bool stuck = false;
};

// Magnitude of the sliding torque at speed |theta_dot| [N*m].
[[nodiscard]] double bit_slip_torque_nm(const Params& p, double abs_speed_rad_s);
// Static (break-away) torque W R_b mu_s [N*m].
[[nodiscard]] double bit_static_torque_nm(const Params& p);
// The Karnopp rule: theta_dot and the net torque on theta with the bit free (I1 theta_ddot).
[[nodiscard]] BitTorque bit_torque(const Params& p, double theta_dot_rad_s, double net_torque_nm);

}  // namespace rigdrive::plant
