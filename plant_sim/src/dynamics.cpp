#include "rigdrive/plant/dynamics.hpp"

#include <cmath>

namespace rigdrive::plant {

// Notation (docs/model.md): M_t = m + m_b, c = m_b e, psi = theta + phi (orbit angle of the
// rotor centre), beta = alpha - psi.

Bending bending_terms(const Params& p, double rho, double phi) {
  Bending b;
  const double kt = p.K_t_n_per_m;
  if (p.chord_bending()) {
    // chord 2 rho sin(phi/2) of the deflection: V = K_t chord^2 / 2 = K_t rho^2 (1 - cos phi)
    const double one_m_cos = 1.0 - std::cos(phi);
    const double s = std::sin(phi);
    b.v_j = kt * rho * rho * one_m_cos;
    b.d_rho_per_rho = 2.0 * kt * one_m_cos;
    b.d_phi_per_rho2 = kt * s;
  } else {
    b.v_j = 0.5 * kt * rho * rho * phi * phi;
    b.d_rho_per_rho = kt * phi * phi;
    b.d_phi_per_rho2 = kt * phi;
  }
  b.d_rho_n = b.d_rho_per_rho * rho;
  b.d_phi_nm = b.d_phi_per_rho2 * rho * rho;
  return b;
}

Mat4 mass_matrix(const Params& p, const Vec4& q) {
  const double mt = p.total_mass_kg();
  const double c = p.m_b_kg * p.e_m;
  const double rho = q[kRho];
  const double b = beta_rad(q);
  const double sb = std::sin(b);
  const double cb = std::cos(b);
  const double mr2 = mt * rho * rho;
  Mat4 m;
  // clang-format off
  m << mt,       0.0,              0.0,          -c * sb,
       0.0,      p.I1_kgm2 + mr2,  mr2,          c * rho * cb,
       0.0,      mr2,              mr2,          c * rho * cb,
       -c * sb,  c * rho * cb,     c * rho * cb, p.I2_kgm2 + p.m_b_kg * p.e_m * p.e_m;
  // clang-format on
  return m;
}

Vec4 solve_mass(const Params& p, const Vec4& q, const Vec4& f) {
  const double mt = p.total_mass_kg();
  const double c = p.m_b_kg * p.e_m;
  const double rho = q[kRho];
  const double b = beta_rad(q);
  const double a_rho_alpha = -c * std::sin(b);       // M(rho, alpha)
  const double b_psi_alpha = c * rho * std::cos(b);  // M(theta|phi, alpha)
  const double k = mt * rho * rho;
  // Rows theta - phi give I1 theta_ddot = f_theta - f_phi. Rows rho, phi, alpha in
  // (rho_ddot, psi_ddot, alpha_ddot): Mt rho_dd + a al_dd = f_rho; k psi_dd + b al_dd = f_phi;
  // a rho_dd + b psi_dd + J al_dd = f_alpha, with a^2/Mt + b^2/k = c^2/Mt.
  const double j_eff = p.I2_kgm2 + p.m_b_kg * p.e_m * p.e_m - c * c / mt;
  const double alpha_dd =
      (f[kAlpha] - a_rho_alpha * f[kRho] / mt - b_psi_alpha * f[kPhi] / k) / j_eff;
  const double rho_dd = (f[kRho] - a_rho_alpha * alpha_dd) / mt;
  const double psi_dd = (f[kPhi] - b_psi_alpha * alpha_dd) / k;
  const double theta_dd = (f[kTheta] - f[kPhi]) / p.I1_kgm2;
  return {rho_dd, theta_dd, psi_dd - theta_dd, alpha_dd};
}

Vec4 velocity_terms(const Params& p, const Vec4& q, const Vec4& qd) {
  const double mt = p.total_mass_kg();
  const double c = p.m_b_kg * p.e_m;
  const double rho = q[kRho];
  const double b = beta_rad(q);
  const double sb = std::sin(b);
  const double cb = std::cos(b);
  const double rhod = qd[kRho];
  const double psid = qd[kTheta] + qd[kPhi];
  const double ad = qd[kAlpha];
  const double h_orbit = 2.0 * mt * rho * rhod * psid - c * rho * ad * ad * sb;
  return {-mt * rho * psid * psid - c * ad * ad * cb, h_orbit, h_orbit,
          c * (2.0 * rhod * psid * cb + rho * psid * psid * sb)};
}

double kinetic_energy_j(const Params& p, const Vec4& q, const Vec4& qd) {
  return 0.5 * qd.dot(mass_matrix(p, q) * qd);
}

double potential_energy_j(const Params& p, const Vec4& q) {
  const double rho = q[kRho];
  const double dr = rho - p.rho0_m;
  const double tw = q[kAlpha] - q[kTheta];
  const double pen = rho - p.clearance_m();
  const double contact = pen > 0.0 ? 0.5 * p.K_p_n_per_m * pen * pen : 0.0;
  return 0.5 * p.K_r_n_per_m * dr * dr + bending_terms(p, rho, q[kPhi]).v_j +
         0.5 * p.K_tor_nm_per_rad * tw * tw + contact;
}

Vec4 potential_gradient(const Params& p, const Vec4& q) {
  const double rho = q[kRho];
  const double tw = q[kAlpha] - q[kTheta];
  const Bending bd = bending_terms(p, rho, q[kPhi]);
  return {p.K_r_n_per_m * (rho - p.rho0_m) + bd.d_rho_n + normal_force_n(p, rho),
          -p.K_tor_nm_per_rad * tw, bd.d_phi_nm, p.K_tor_nm_per_rad * tw};
}

double normal_force_n(const Params& p, double rho_m) {
  const double pen = rho_m - p.clearance_m();
  return pen > 0.0 ? p.K_p_n_per_m * pen : 0.0;
}

double relative_velocity_m_s(const Params& p, const Vec4& q, const Vec4& qd) {
  return slip_jacobian(p, q).dot(qd);
}

Vec4 slip_jacobian(const Params& p, const Vec4& q) {
  return {0.0, q[kRho], q[kRho], p.rotor_radius_m()};
}

Vec4 damping_forces(const Params& p, const Vec4& q, const Vec4& qd) {
  const double rho = q[kRho];
  const double psid = qd[kTheta] + qd[kPhi];
  const double twd = qd[kAlpha] - qd[kTheta];
  const double whirl = -p.damping_t_ns_per_m * rho * rho * psid;  // D = c_t (rho psi_dot)^2 / 2
  const double tor = p.damping_tor_nms_per_rad * twd;             // D = c_tor twist_rate^2 / 2
  return {-p.damping_r_ns_per_m * qd[kRho], whirl + tor, whirl, -tor};
}

Vec4 applied_forces(const Params& p, const Vec4& q, const Vec4& qd, double motor_torque_nm,
                    const Vec4& disturbance) {
  Vec4 f = damping_forces(p, q, qd) + disturbance;
  f[kAlpha] += motor_torque_nm;
  return f;
}

Vec4 friction_forces(const Params& p, const Vec4& q, double tangential_force_n) {
  return -tangential_force_n * slip_jacobian(p, q);
}

Vec4 free_forces(const Params& p, const Vec4& q, const Vec4& qd, double motor_torque_nm,
                 const Vec4& disturbance) {
  return applied_forces(p, q, qd, motor_torque_nm, disturbance) - velocity_terms(p, q, qd) -
         potential_gradient(p, q);
}

double stick_force_n(const Params& p, const Vec4& q, const Vec4& qd, const Vec4& f) {
  const Vec4 j = slip_jacobian(p, q);
  const Vec4 minv_f = solve_mass(p, q, f);
  const Vec4 minv_j = solve_mass(p, q, j);
  const double jdot_qd = qd[kRho] * (qd[kTheta] + qd[kPhi]);  // d/dt(J) q_dot
  return (j.dot(minv_f) + jdot_qd) / j.dot(minv_j);
}

FrictionDecision friction_rule(bool in_contact, double v_rel_m_s, double f_tequ_n,
                               double f_normal_n, double mu, double v_stick_m_s) {
  if (!in_contact) return {ContactMode::kFree, 0.0};
  const double f_max = mu * f_normal_n;
  if (std::abs(v_rel_m_s) <= v_stick_m_s) {
    // Rolling without slip while the needed force is inside the friction cone (the paper's
    // (13) prints the inequality the wrong way round).
    if (std::abs(f_tequ_n) <= f_max) return {ContactMode::kStick, f_tequ_n};
    // Breaks away: slides the way the other forces push it.
    return {ContactMode::kSlip, std::copysign(f_max, f_tequ_n)};
  }
  // Sliding: friction opposes V_rel (power -F_t V_rel < 0).
  return {ContactMode::kSlip, std::copysign(f_max, v_rel_m_s)};
}

Vec4 accelerations(const Params& p, const Vec4& q, const Vec4& qd, double motor_torque_nm,
                   const Vec4& disturbance, double tangential_force_n) {
  const Vec4 f = free_forces(p, q, qd, motor_torque_nm, disturbance) +
                 friction_forces(p, q, tangential_force_n);
  return solve_mass(p, q, f);
}

StageTerms stage_terms(const Params& p, const Vec4& q, const Vec4& qd, double motor_torque_nm,
                       const Vec4& disturbance, bool contact) {
  const double mt = p.total_mass_kg();
  const double c = p.m_b_kg * p.e_m;
  const double rho = q[kRho];
  const double phi = q[kPhi];
  const double b = beta_rad(q);
  const double sb = std::sin(b);
  const double cb = std::cos(b);
  const double rhod = qd[kRho];
  const double psid = qd[kTheta] + qd[kPhi];
  const double ad = qd[kAlpha];
  const double tw = q[kAlpha] - q[kTheta];
  const double twd = ad - qd[kTheta];
  StageTerms t;
  // Rayleigh damping (radial, whirl, torsion)
  const double whirl = -p.damping_t_ns_per_m * rho * rho * psid;
  const double tor = p.damping_tor_nms_per_rad * twd;
  t.q_damp = Vec4(-p.damping_r_ns_per_m * rhod, whirl + tor, whirl, -tor);
  // velocity terms h
  const double h_rho = -mt * rho * psid * psid - c * ad * ad * cb;
  const double h_orb = 2.0 * mt * rho * rhod * psid - c * rho * ad * ad * sb;
  const double h_al = c * (2.0 * rhod * psid * cb + rho * psid * psid * sb);
  // potential gradient
  const double contact_n = contact ? p.K_p_n_per_m * (rho - p.clearance_m()) : 0.0;
  const Bending bd = bending_terms(p, rho, phi);
  const double g_rho = p.K_r_n_per_m * (rho - p.rho0_m) + bd.d_rho_n + contact_n;
  const double g_th = -p.K_tor_nm_per_rad * tw;
  const double g_ph = bd.d_phi_nm;
  t.q_dist = disturbance;
  t.f = t.q_damp + disturbance;
  t.f[kRho] -= h_rho + g_rho;
  t.f[kTheta] -= h_orb + g_th;
  t.f[kPhi] -= h_orb + g_ph;
  t.f[kAlpha] += motor_torque_nm - h_al + g_th;  // dV/dalpha = -dV/dtheta
  // closed-form M^-1 (see solve_mass)
  const double a_ra = -c * sb;
  const double b_pa = c * rho * cb;
  const double k = mt * rho * rho;
  const double inv_j_eff = 1.0 / (p.I2_kgm2 + p.m_b_kg * p.e_m * p.e_m - c * c / mt);
  const auto solve = [&](const Vec4& f) {
    const double al = (f[kAlpha] - a_ra * f[kRho] / mt - b_pa * f[kPhi] / k) * inv_j_eff;
    const double th = (f[kTheta] - f[kPhi]) / p.I1_kgm2;
    return Vec4((f[kRho] - a_ra * al) / mt, th, (f[kPhi] - b_pa * al) / k - th, al);
  };
  t.minv_f = solve(t.f);
  t.j = Vec4(0.0, rho, rho, p.rotor_radius_m());
  t.minv_j = solve(t.j);
  t.jdot_qd_m_s2 = rhod * psid;
  return t;
}

}  // namespace rigdrive::plant
