#include "rigdrive/plant/cartesian.hpp"

#include <cmath>
#include <numbers>

namespace rigdrive::plant::cart {

double nearest_branch(double psi_ref, double x, double y) {
  if (x == 0.0 && y == 0.0) return psi_ref;
  const double two_pi = 2.0 * std::numbers::pi;
  double d = std::atan2(y, x) - psi_ref;
  d -= two_pi * std::round(d / two_pi);
  return psi_ref + d;
}

CState from_polar(const State& x) {
  const double psi = x[kTheta] + x[kPhi];
  const double cp = std::cos(psi);
  const double sp = std::sin(psi);
  const double rho = x[kRho];
  const double vt = rho * (x[kThetaDot] + x[kPhiDot]);
  CState y;
  y << rho * cp, rho * sp, x[kTheta], x[kAlpha], x[kRhoDot] * cp - vt * sp,
      x[kRhoDot] * sp + vt * cp, x[kThetaDot], x[kAlphaDot];
  return y;
}

State to_polar(const CState& y, double psi) {
  const double rho = std::hypot(y[kX], y[kY]);
  State x;
  double rhod = 0.0;
  double psid = 0.0;
  if (rho > 0.0) {
    rhod = (y[kX] * y[kXd] + y[kY] * y[kYd]) / rho;
    psid = (y[kX] * y[kYd] - y[kY] * y[kXd]) / (rho * rho);
  } else {
    rhod = std::hypot(y[kXd], y[kYd]);
  }
  x << rho, y[kTh], psi - y[kTh], y[kAl], rhod, y[kThd], psid - y[kThd], y[kAld];
  return x;
}

Mat4 mass_matrix(const Params& p, const Vec4& c) {
  const double mt = p.total_mass_kg();
  const double cu = p.m_b_kg * p.e_m;
  const double sa = std::sin(c[kAl]);
  const double ca = std::cos(c[kAl]);
  Mat4 m;
  // clang-format off
  m << mt,       0.0,     0.0,       -cu * sa,
       0.0,      mt,      0.0,       cu * ca,
       0.0,      0.0,     p.I1_kgm2, 0.0,
       -cu * sa, cu * ca, 0.0,       p.I2_kgm2 + p.m_b_kg * p.e_m * p.e_m;
  // clang-format on
  return m;
}

Vec4 solve_mass(const Params& p, const Vec4& c, const Vec4& f) {
  const double mt = p.total_mass_kg();
  const double cu = p.m_b_kg * p.e_m;
  const double a = -cu * std::sin(c[kAl]);
  const double b = cu * std::cos(c[kAl]);
  // Schur complement of the translation block: J2 - (a^2 + b^2)/M_t = J2 - c^2/M_t > 0.
  const double j_eff = p.I2_kgm2 + p.m_b_kg * p.e_m * p.e_m - cu * cu / mt;
  const double al = (f[kAl] - (a * f[kX] + b * f[kY]) / mt) / j_eff;
  return {(f[kX] - a * al) / mt, (f[kY] - b * al) / mt, f[kTh] / p.I1_kgm2, al};
}

Vec4 velocity_terms(const Params& p, const Vec4& c, const Vec4& cd) {
  const double cu = p.m_b_kg * p.e_m;
  const double w2 = cd[kAl] * cd[kAl];
  return {-cu * w2 * std::cos(c[kAl]), -cu * w2 * std::sin(c[kAl]), 0.0, 0.0};
}

double kinetic_energy_j(const Params& p, const Vec4& c, const Vec4& cd) {
  return 0.5 * cd.dot(cart::mass_matrix(p, c) * cd);
}

double potential_energy_j(const Params& p, const Vec4& c, double psi) {
  const double rho = std::hypot(c[kX], c[kY]);
  const double dr = rho - p.rho0_m;
  const double tw = c[kAl] - c[kTh];
  const double pen = rho - p.clearance_m();
  const double contact = pen > 0.0 ? 0.5 * p.K_p_n_per_m * pen * pen : 0.0;
  return 0.5 * p.K_r_n_per_m * dr * dr + bending_terms(p, rho, psi - c[kTh]).v_j +
         0.5 * p.K_tor_nm_per_rad * tw * tw + contact;
}

Vec4 potential_gradient(const Params& p, const Vec4& c, double psi, bool contact) {
  const double x = c[kX];
  const double y = c[kY];
  const double rho = std::hypot(x, y);
  const double tw = c[kAl] - c[kTh];
  const Bending bd = bending_terms(p, rho, psi - c[kTh]);
  // Radial forces as (dV/drho)/rho times r_c (no division by rho in the bending part).
  double radial_per_rho = bd.d_rho_per_rho;
  if (rho > 0.0) {
    radial_per_rho += p.K_r_n_per_m * (1.0 - p.rho0_m / rho);
    if (contact) radial_per_rho += p.K_p_n_per_m * (1.0 - p.clearance_m() / rho);
  }
  // Tangential: (1/rho) dV/dpsi e_psi = (dV/dphi / rho^2) (-y, x).
  const double tang = bd.d_phi_per_rho2;
  return {radial_per_rho * x - tang * y, radial_per_rho * y + tang * x,
          -p.K_tor_nm_per_rad * tw - bd.d_phi_nm, p.K_tor_nm_per_rad * tw};
}

Vec4 damping_forces(const Params& p, const Vec4& c, const Vec4& cd) {
  const double rho = std::hypot(c[kX], c[kY]);
  double fx = 0.0;
  double fy = 0.0;
  if (rho > 0.0) {
    const double ex = c[kX] / rho;
    const double ey = c[kY] / rho;
    const double vr = cd[kX] * ex + cd[kY] * ey;   // rho_dot
    const double vt = -cd[kX] * ey + cd[kY] * ex;  // rho psi_dot
    fx = -p.damping_r_ns_per_m * vr * ex + p.damping_t_ns_per_m * vt * ey;
    fy = -p.damping_r_ns_per_m * vr * ey - p.damping_t_ns_per_m * vt * ex;
  } else {  // direction undefined on the axis: isotropic mean (a point of measure zero)
    const double cm = 0.5 * (p.damping_r_ns_per_m + p.damping_t_ns_per_m);
    fx = -cm * cd[kX];
    fy = -cm * cd[kY];
  }
  const double tor = p.damping_tor_nms_per_rad * (cd[kAl] - cd[kTh]);
  return {fx, fy, tor, -tor};
}

Vec4 disturbance_forces(const Vec4& c, const Vec4& d) {
  const double rho = std::hypot(c[kX], c[kY]);
  Vec4 q(0.0, 0.0, d[kTheta] - d[kPhi], d[kAlpha]);
  if (rho > 0.0) {
    const double ex = c[kX] / rho;
    const double ey = c[kY] / rho;
    const double ft = d[kPhi] / rho;
    q[kX] = d[kRho] * ex - ft * ey;
    q[kY] = d[kRho] * ey + ft * ex;
  }
  return q;
}

Vec4 slip_jacobian(const Params& p, const Vec4& c) {
  const double rho = std::hypot(c[kX], c[kY]);
  if (!(rho > 0.0)) return {0.0, 0.0, 0.0, p.rotor_radius_m()};
  return {-c[kY] / rho, c[kX] / rho, 0.0, p.rotor_radius_m()};
}

StageTerms stage_terms(const Params& p, const Vec4& c, const Vec4& cd, double motor_torque_nm,
                       const Vec4& disturbance_polar, bool contact, double psi_ref) {
  const double psi = nearest_branch(psi_ref, c[kX], c[kY]);
  StageTerms t;
  t.q_damp = cart::damping_forces(p, c, cd);
  t.q_dist = disturbance_forces(c, disturbance_polar);
  t.f = t.q_damp + t.q_dist - cart::velocity_terms(p, c, cd) -
        cart::potential_gradient(p, c, psi, contact);
  t.f[kAl] += motor_torque_nm;
  t.minv_f = cart::solve_mass(p, c, t.f);
  t.j = cart::slip_jacobian(p, c);
  t.minv_j = cart::solve_mass(p, c, t.j);
  // d/dt(e_psi) = -psi_dot e_rho, so J_dot c_dot = -psi_dot rho_dot = -(v.e_psi)(v.e_rho)/rho.
  const double rho2 = c[kX] * c[kX] + c[kY] * c[kY];
  if (rho2 > 0.0) {
    const double vr_rho = c[kX] * cd[kX] + c[kY] * cd[kY];
    const double vt_rho = c[kX] * cd[kY] - c[kY] * cd[kX];
    t.jdot_qd_m_s2 = -vt_rho * vr_rho / (rho2 * std::sqrt(rho2));
  }
  return t;
}

}  // namespace rigdrive::plant::cart
