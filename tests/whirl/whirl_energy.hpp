// Whirl-energy bookkeeping on the plant model (docs/whirl-damping.md): E_w and the power that
// flows into it by path, evaluated with the plant's own M(q), forces and accelerations.
#pragma once

#include <cmath>

#include "rigdrive/plant/dynamics.hpp"
#include "rigdrive/plant/params.hpp"

namespace rigdrive::whirl {

using plant::Params;
using plant::State;
using plant::Vec4;

// E_w = M_t (rho_dot^2 + rho^2 psi_dot^2)/2 + K_r (rho-rho0)^2/2 + K_t (rho phi)^2/2 + contact.
inline double whirl_energy_j(const Params& p, const State& x) {
  const double mt = p.total_mass_kg();
  const double rho = x[0], phi = x[2], rhod = x[4], psid = x[5] + x[6];
  const double dr = rho - p.rho0_m;
  const double pen = rho - p.clearance_m();
  const double contact = pen > 0.0 ? 0.5 * p.K_p_n_per_m * pen * pen : 0.0;
  return 0.5 * mt * (rhod * rhod + rho * rho * psid * psid) + 0.5 * p.K_r_n_per_m * dr * dr +
         0.5 * p.K_t_n_per_m * rho * rho * phi * phi + contact;
}

// dE_w/dt straight from the chain rule with the plant's accelerations (no path split).
inline double whirl_energy_rate_w(const Params& p, const State& x, const Vec4& qdd) {
  const double mt = p.total_mass_kg();
  const double rho = x[0], phi = x[2], rhod = x[4], psid = x[5] + x[6];
  const double d_rho = mt * rho * psid * psid + p.K_r_n_per_m * (rho - p.rho0_m) +
                       p.K_t_n_per_m * rho * phi * phi + plant::normal_force_n(p, rho);
  const double d_phi = p.K_t_n_per_m * rho * rho * phi;
  return d_rho * rhod + d_phi * x[6] + mt * (rhod * qdd[0] + rho * rho * psid * (qdd[1] + qdd[2]));
}

struct WhirlPowers {
  double unbalance_torque_w = 0.0;  // direct torque share b(x) u of the unbalance path
  double unbalance_rest_w = 0.0;    // rest of the unbalance path (alpha_dot^2, other torques)
  double bending_w = 0.0;           // -K_t rho^2 phi theta_dot
  double friction_w = 0.0;          // -F_t rho psi_dot
  double viscous_w = 0.0;           // lateral viscous damping (plant option, default 0)
  [[nodiscard]] double total_w() const {
    return unbalance_torque_w + unbalance_rest_w + bending_w + friction_w + viscous_w;
  }
};

// b(x) = dP/du = -(M_t c / Delta) s_w: instantaneous power of unit motor torque into E_w.
inline double torque_power_coeff(const Params& p, const State& x) {
  const double mt = p.total_mass_kg();
  const double c = p.m_b_kg * p.e_m;
  const double delta = p.e_m * p.e_m * p.m_kg * p.m_b_kg + p.I2_kgm2 * mt;
  const double beta = x[3] - x[1] - x[2];
  const double s_w = x[0] * (x[5] + x[6]) * std::cos(beta) - x[4] * std::sin(beta);
  return -(mt * c / delta) * s_w;
}

// Path split of dE_w/dt at state x with torque u and tangential contact force f_t.
inline WhirlPowers whirl_powers(const Params& p, const State& x, double u_nm, double f_t_n) {
  const Vec4 q = x.head<4>(), qd = x.tail<4>();
  const Vec4 qdd = plant::accelerations(p, q, qd, u_nm, Vec4::Zero(), f_t_n);
  const double c = p.m_b_kg * p.e_m;
  const double rho = x[0], rhod = x[4], psid = x[5] + x[6], ad = x[7];
  const double beta = x[3] - x[1] - x[2];
  const double v_ea = rhod * std::cos(beta) + rho * psid * std::sin(beta);
  const double v_na = rho * psid * std::cos(beta) - rhod * std::sin(beta);
  WhirlPowers w;
  const double p_unb = c * (ad * ad * v_ea - qdd[3] * v_na);
  w.unbalance_torque_w = torque_power_coeff(p, x) * u_nm;
  w.unbalance_rest_w = p_unb - w.unbalance_torque_w;
  w.bending_w = -p.K_t_n_per_m * rho * rho * x[2] * x[5];
  w.friction_w = -f_t_n * rho * psid;
  w.viscous_w =
      -p.damping_r_ns_per_m * rhod * rhod - p.damping_t_ns_per_m * rho * rho * psid * psid;
  return w;
}

}  // namespace rigdrive::whirl
