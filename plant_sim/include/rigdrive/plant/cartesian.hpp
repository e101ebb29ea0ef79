#pragma once
// The same Lagrangian (paper eqs. 2-4) in coordinates regular on the shell's axis: the rotor
// centre r_c = (x, y) in Cartesian coordinates, the stator angle theta and the rotor angle alpha,
//
//   c = [x y theta alpha],   y_c = [c; c_dot].
//
// The orbit angle psi = theta + phi is not a coordinate here: it is carried alongside the state,
// unwrapped by continuity (nearest_branch), because the paper's bending term K_t (rho phi)^2 / 2 is
// not 2*pi-periodic in psi. The polar state [rho theta phi alpha ...] is derived (to_polar) for
// the output and the sensors. Derivation and the checks: docs/model.md section 2a.

#include <Eigen/Core>

#include "rigdrive/plant/dynamics.hpp"
#include "rigdrive/plant/params.hpp"

namespace rigdrive::plant::cart {

enum Index : int { kX = 0, kY = 1, kTh = 2, kAl = 3, kXd = 4, kYd = 5, kThd = 6, kAld = 7 };
using CState = Eigen::Matrix<double, 8, 1>;

// psi_ref + the angle of (x, y) wrapped to within pi of psi_ref (psi_ref on the axis).
[[nodiscard]] double nearest_branch(double psi_ref_rad, double x_m, double y_m);

// Polar state -> Cartesian state (and the unwrapped orbit angle psi = theta + phi).
[[nodiscard]] CState from_polar(const State& x);
// Cartesian state and unwrapped psi -> polar state. On the axis (rho = 0) the orbit rate is
// taken as 0 and rho_dot = |v| (the kinetic energy is still exact).
[[nodiscard]] State to_polar(const CState& y, double psi_rad);

// M(c) = | M_t       0        0   -m_b e sin(alpha) |
//        | 0         M_t      0    m_b e cos(alpha) |
//        | 0         0        I1   0                |
//        | sym       sym      0    I2 + m_b e^2     |   SPD everywhere (det = I1 M_t (M_t J2 -
//        c^2)).
[[nodiscard]] Mat4 mass_matrix(const Params& p, const Vec4& c);
// M^-1 f in closed form.
[[nodiscard]] Vec4 solve_mass(const Params& p, const Vec4& c, const Vec4& f);
// h = M_dot c_dot - dT/dc = [-m_b e alpha_dot^2 cos(alpha), -m_b e alpha_dot^2 sin(alpha), 0, 0].
[[nodiscard]] Vec4 velocity_terms(const Params& p, const Vec4& c, const Vec4& cd);
[[nodiscard]] double kinetic_energy_j(const Params& p, const Vec4& c, const Vec4& cd);
// V and dV/dc with phi = psi - theta (psi on the branch given). The ring spring
// K_r (rho - rho0)^2 / 2 has a cone point on the axis (force K_r rho0 outwards on every side);
// its gradient is taken as 0 exactly at rho = 0.
[[nodiscard]] double potential_energy_j(const Params& p, const Vec4& c, double psi_rad);
[[nodiscard]] Vec4 potential_gradient(const Params& p, const Vec4& c, double psi_rad, bool contact);
// Rayleigh damping of the polar model, written in these coordinates.
[[nodiscard]] Vec4 damping_forces(const Params& p, const Vec4& c, const Vec4& cd);
// A generalised disturbance given in the polar coordinates (rho, theta, phi, alpha), mapped by
// equal power: F = d_rho e_rho + (d_phi / rho) e_psi, Q_theta = d_theta - d_phi, Q_alpha = d_alpha.
[[nodiscard]] Vec4 disturbance_forces(const Vec4& c, const Vec4& d_polar);
// Slip velocity V_rel = R alpha_dot + v . e_psi = J c_dot, J = [-y/rho, x/rho, 0, R].
[[nodiscard]] Vec4 slip_jacobian(const Params& p, const Vec4& c);

// One integrator stage (as plant::stage_terms) in these coordinates; psi_ref picks the branch.
[[nodiscard]] StageTerms stage_terms(const Params& p, const Vec4& c, const Vec4& cd,
                                     double motor_torque_nm, const Vec4& disturbance_polar,
                                     bool contact, double psi_ref_rad);

}  // namespace rigdrive::plant::cart
