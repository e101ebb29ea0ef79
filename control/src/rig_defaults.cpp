// Defaults from the rig (docs/control.md, "Defaults from the rig"). Every tuning number that has
// a unit is the value chosen on the paper's rig times the ratio of this rig's scale of that
// unit to the paper rig's: the dimensionless design is the paper's, so the same defaults serve
// a rig ten thousand times heavier, and on the paper's rig they are its values exactly.
#include <cmath>

#include "rigdrive/control/controller.hpp"

namespace rigdrive::control {
namespace {

// The scales of a rig: speed w_ref, time 1/w_t (torsion mode), angle w_ref / w_t, acceleration
// w_ref w_t, torque u_max, input gain g4 = 1/J, drive inertia I1 + J, impedance sqrt(K_tor I1),
// clearance.
struct Scales {
  double speed, mode, torque, g4, inertia, impedance, clearance, rho, unbalance_lever;
  [[nodiscard]] double angle() const { return speed / mode; }
  [[nodiscard]] double accel() const { return speed * mode; }
};

Scales scales_of(const rig::Rig& r) {
  const rig::Params& p = r.model;
  // Whirl: u_w = k s_w drains whirl energy M_t v^2 / 2 at sigma = k m_b e / Delta
  // (docs/whirl-damping.md): k scales as sigma Delta / (m_b e), sigma as the rotation speed.
  const double delta = p.e_m * p.e_m * p.m_kg * p.m_b_kg + p.I2_kgm2 * p.total_mass_kg();
  const double lever = p.m_b_kg * p.e_m;
  return {r.ref_speed_rad_s,
          rig::torsion_mode_rad_s(r),
          r.torque_limit_nm,
          1.0 / rig::rotor_inertia_kgm2(r),
          rig::drive_inertia_kgm2(r),
          std::sqrt(p.K_tor_nm_per_rad * p.I1_kgm2),
          rig::clearance_m(r),
          rig::reference_rho_m(r),
          r.lateral && lever > 0.0 ? r.ref_speed_rad_s * delta / lever : 0.0};
}

void derive(double& v, double value) {
  if (std::isnan(v)) v = value;
}

}  // namespace

ControllerSettings with_rig_defaults(const ControllerSettings& in) {
  ControllerSettings s = in;
  const Scales k = scales_of(s.rig);
  const Scales p = scales_of(rig::Rig{});  // the paper's rig, where the values were chosen
  // x: this rig's scale over the paper's, for the quantity's unit.
  const double speed = k.speed / p.speed, angle = k.angle() / p.angle(),
               accel = k.accel() / p.accel(), torque = k.torque / p.torque, g4 = k.g4 / p.g4,
               rate = k.mode / p.mode, clearance = k.clearance / p.clearance;
  // Bryson's rule: 1 / (acceptable error)^2, the acceptable errors in the rig's scales (on the
  // paper's rig 0.0316 rad, 1 rad/s = 1.91 w_ref, 0.2 N m = twice the torque limit).
  derive(s.lq_q_angle, 1000.0 / (angle * angle));
  derive(s.lq_q_speed, 1.0 / (speed * speed));
  derive(s.lq_r_torque, 25.0 / (torque * torque));
  // Adaptation: gamma_f [1/s] with the torsion mode; gamma_g so that Theta_g / g4 moves at the
  // paper's rate (in torsion periods) for the same s / w_ref and u / u_max.
  derive(s.gamma_f, 9.0 * rate);
  derive(s.gamma_g, 0.1 * rate * g4 / (speed * torque));
  derive(s.kappa_f, 0.04 * accel);
  derive(s.g_reg, 1e-6 * g4);
  for (double& v : s.theta_f_init) derive(v, 0.03 * accel);
  for (double& v : s.theta_g_init) derive(v, 0.01 * g4);
  derive(s.theta_f_max, 1.0e3 * accel);
  derive(s.theta_g_max, 1.0e4 * g4);
  derive(s.ref_rho_m, k.rho);
  const auto range = [&](int i, double centre, double half) {
    derive(s.ranges[static_cast<std::size_t>(i)].min, centre - half);
    derive(s.ranges[static_cast<std::size_t>(i)].max, centre + half);
  };
  // Fuzzy ranges: rho within 2.6 % of the clearance around ref_rho, the speeds as multiples of
  // w_ref (the paper's rig: 0.0185..0.0195 m, +-0.5 m/s, +-1 and +-0.5 rad/s).
  range(state::kRho, s.ref_rho_m, 0.0005 * clearance);
  range(state::kRhoDot, 0.0, 0.5 * clearance * rate);
  range(state::kThetaDot, 0.0, 1.0 * speed);
  range(state::kAlphaDot, 0.0, 1.0 * speed);
  range(state::kPhiDot, 0.0, 0.5 * speed);
  // pid: kp / (I1 + J) and ki / kp fixed fractions of the torsion mode (0.112 w_t and 0.070 w_t:
  // kp 0.05, ki 0.2 on the paper's rig); the integral clamp is the torque limit.
  const double inertia = k.inertia / p.inertia;
  derive(s.pid_kp, 0.05 * inertia * rate);
  derive(s.pid_ki, 0.2 * inertia * rate * rate);
  derive(s.pid_integral_limit_nm, 0.1 * torque);
  // Whirl (no lever: gain 0, and the whirl variants refuse the rig).
  derive(s.whirl_gain_ns, 0.7 * k.unbalance_lever / p.unbalance_lever);
  derive(s.whirl_torque_max_nm, 0.1 * torque);
  derive(s.whirl_decouple_s, 1.0 / speed);
  derive(s.whirl_inertia_kgm2, 7.8e-3 * inertia);  // I1 + I2 on the paper's rig
  // Twist damping: 0.12 of the string's impedance, its share half the torque limit.
  derive(s.torsion_gain_nms, 0.02 * k.impedance / p.impedance);
  derive(s.torsion_torque_max_nm, 0.05 * torque);
  derive(s.open_loop_torque_nm, 1.02e-2 * torque);
  return s;
}

}  // namespace rigdrive::control
