#pragma once
// Equations of motion of the 4-DOF drill string, derived from the Lagrangian (paper eqs. 2-3)
// and the virtual work (eq. 4):
//
//   M(q) q_ddot + h(q, q_dot) + dV/dq = Q(q, q_dot, u, F_t)
//
// with q = [rho theta phi alpha]. All functions here are pure: they can be evaluated at any
// state (tests, controllers' model-based parts, analysis tools). Derivation: docs/model.md.

#include <Eigen/Core>

#include "rigdrive/common/state_index.hpp"
#include "rigdrive/plant/params.hpp"

namespace rigdrive::plant {

// x = [rho theta phi alpha rho_dot theta_dot phi_dot alpha_dot] (m, rad, rad, rad, m/s, rad/s...)
using State = Eigen::Matrix<double, 8, 1>;
using Vec4 = Eigen::Vector4d;
using Mat4 = Eigen::Matrix4d;

using state::Coord;
using state::kAlpha;
using state::kAlphaDot;
using state::kPhi;
using state::kPhiDot;
using state::kRho;
using state::kRhoDot;
using state::kTheta;
using state::kThetaDot;

[[nodiscard]] inline Vec4 positions(const State& x) {
  return x.head<4>();
}
[[nodiscard]] inline Vec4 velocities(const State& x) {
  return x.tail<4>();
}

// beta = alpha - (theta + phi): angle of the unbalanced mass relative to the rotor's radial line.
[[nodiscard]] inline double beta_rad(const Vec4& q) {
  return q[kAlpha] - q[kTheta] - q[kPhi];
}

// Bending potential V_b(rho, phi) and its partial derivatives, in the form chosen by
// p.bending_chord: the paper's K_t (rho phi)^2 / 2, or the chord form K_t rho^2 (1 - cos phi)
// (docs/model.md section 2a). The quotients are given without dividing by rho, so the
// Cartesian model can use them on the axis.
struct Bending {
  double v_j = 0.0;             // V_b
  double d_rho_n = 0.0;         // dV_b/drho
  double d_phi_nm = 0.0;        // dV_b/dphi
  double d_rho_per_rho = 0.0;   // (dV_b/drho) / rho
  double d_phi_per_rho2 = 0.0;  // (dV_b/dphi) / rho^2
};
[[nodiscard]] Bending bending_terms(const Params& p, double rho_m, double phi_rad);

// Mass matrix M(q): symmetric, positive definite for rho > 0 (det M is proportional to rho^2).
[[nodiscard]] Mat4 mass_matrix(const Params& p, const Vec4& q);

// M(q)^-1 f in closed form (docs/model.md): theta_ddot = (f_theta - f_phi) / I1, then the
// (rho, psi = theta + phi, alpha) block by elimination; the only singular factor is
// 1 / ((m + m_b) rho^2). Requires rho > 0.
[[nodiscard]] Vec4 solve_mass(const Params& p, const Vec4& q, const Vec4& f);

// Velocity terms h(q, q_dot) = M_dot q_dot - dT/dq (centrifugal, Coriolis, unbalance).
[[nodiscard]] Vec4 velocity_terms(const Params& p, const Vec4& q, const Vec4& qd);

// Kinetic energy T = q_dot' M q_dot / 2 [J].
[[nodiscard]] double kinetic_energy_j(const Params& p, const Vec4& q, const Vec4& qd);

// Potential energy V [J], including the contact spring K_p (rho - delta)^2 / 2 when rho > delta.
[[nodiscard]] double potential_energy_j(const Params& p, const Vec4& q);

// Gradient dV/dq of the potential (contact term included when rho > delta).
[[nodiscard]] Vec4 potential_gradient(const Params& p, const Vec4& q);

// Normal contact force (eq. 12): 0 for rho <= delta, K_p (rho - delta) beyond [N].
[[nodiscard]] double normal_force_n(const Params& p, double rho_m);

// Relative (slip) velocity of the rotor surface at the contact point:
// V_rel = R alpha_dot + rho (theta_dot + phi_dot) = J(q) q_dot  [m/s].
[[nodiscard]] double relative_velocity_m_s(const Params& p, const Vec4& q, const Vec4& qd);
// J(q) = dV_rel/dq_dot = [0, rho, rho, R]. The tangential force enters as Q = -F_t J'.
[[nodiscard]] Vec4 slip_jacobian(const Params& p, const Vec4& q);

// Generalised forces of everything except the contact friction: the motor torque on alpha,
// an external generalised disturbance d, and the optional viscous damping (Rayleigh).
[[nodiscard]] Vec4 applied_forces(const Params& p, const Vec4& q, const Vec4& qd,
                                  double motor_torque_nm, const Vec4& disturbance);
// Damping part alone (its power q_dot' Q_damp is never positive).
[[nodiscard]] Vec4 damping_forces(const Params& p, const Vec4& q, const Vec4& qd);
// Generalised force of a tangential contact force F_t (virtual work, eq. 4): -F_t J(q)'.
// Convention: F_t > 0 opposes positive V_rel, so friction power is -F_t V_rel.
[[nodiscard]] Vec4 friction_forces(const Params& p, const Vec4& q, double tangential_force_n);

// Everything acting on the accelerations but the tangential contact force:
// f = Q_applied - h - dV/dq, so that M q_ddot = f - F_t J'.
[[nodiscard]] Vec4 free_forces(const Params& p, const Vec4& q, const Vec4& qd,
                               double motor_torque_nm, const Vec4& disturbance);

// Tangential force that keeps the contact point rolling without slip (dV_rel/dt = 0), given
// the other forces: F_tequ = (J M^-1 f + dJ/dt q_dot) / (J M^-1 J'). This is the exact
// counterpart of the paper's eq. (15), which is its rigid free-rotor special case.
[[nodiscard]] double stick_force_n(const Params& p, const Vec4& q, const Vec4& qd, const Vec4& f);

// Stick-slip rule (eqs. 13-14, corrected). Inputs: whether in contact, V_rel, the force needed
// to stick F_tequ, the normal force and mu; v_stick_m_s is the tolerance for "V_rel = 0".
enum class ContactMode { kFree, kStick, kSlip };
struct FrictionDecision {
  ContactMode mode = ContactMode::kFree;
  double tangential_force_n = 0.0;  // F_t in the sign convention of friction_forces()
};
[[nodiscard]] FrictionDecision friction_rule(bool in_contact, double v_rel_m_s, double f_tequ_n,
                                             double f_normal_n, double mu, double v_stick_m_s);

// Accelerations q_ddot = M^-1 (f - F_t J'). Requires rho > 0.
[[nodiscard]] Vec4 accelerations(const Params& p, const Vec4& q, const Vec4& qd,
                                 double motor_torque_nm, const Vec4& disturbance,
                                 double tangential_force_n);

// Everything one integrator stage needs, evaluated with a single sin/cos of beta (the hot path;
// tested against the functions above). `contact` is lambda held fixed by the caller; the
// contact spring is then K_p (rho - delta) on both sides of rho = delta (smooth extension,
// so a sub-step that ends on a located switch keeps RK4's order).
struct StageTerms {
  Vec4 f;                     // Q_applied - h - dV/dq (friction excluded)
  Vec4 minv_f;                // M^-1 f
  Vec4 minv_j;                // M^-1 J'
  Vec4 j;                     // J = dV_rel/dq_dot
  Vec4 q_damp;                // damping part of Q_applied
  Vec4 q_dist;                // the disturbance as a generalised force of these coordinates
  double jdot_qd_m_s2 = 0.0;  // dJ/dt q_dot
};
[[nodiscard]] StageTerms stage_terms(const Params& p, const Vec4& q, const Vec4& qd,
                                     double motor_torque_nm, const Vec4& disturbance, bool contact);

}  // namespace rigdrive::plant
