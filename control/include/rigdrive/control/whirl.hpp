// Active whirl damping (derivation in docs/whirl-damping.md).
//
// Whirl energy of the rotor centre (mass M_t = m + m_b at r_c = rho (cos psi, sin psi),
// psi = theta + phi):
//   E_w = M_t (rho_dot^2 + rho^2 psi_dot^2) / 2 + K_r (rho - rho0)^2 / 2 + K_t (rho phi)^2 / 2
//         + contact spring.
// From M(q) q_ddot + h + dV/dq = Q, its rate splits into paths
//   dE_w/dt = P_unb + P_bend + P_fric (+ viscous),
//   P_unb  = c [alpha_dot^2 (v_c . e_a) - alpha_ddot (v_c . n_a)]   (unbalance, c = m_b e)
//   P_bend = -K_t rho^2 phi theta_dot                                (stator turning the bent
//                                                                      shaft: bending/torsion)
//   P_fric = -F_t rho psi_dot                                        (shell friction)
// with e_a = (cos alpha, sin alpha), n_a = (-sin alpha, cos alpha). The motor torque u enters
// only through alpha_ddot (g2 = (M^-1)_24 = 0: the stator feels u only after the torsion
// spring), so the instantaneous power of u into E_w is
//   dP/du = -(M_t c / Delta) s_w,  s_w = v_c . n_a = rho psi_dot cos(beta) - rho_dot sin(beta),
// Delta = e^2 m m_b + I2 M_t > 0. A torque u_w = k s_w (k >= 0) therefore always drains E_w:
// its power is -(M_t c / Delta) k s_w^2 <= 0, for every positive parameter set.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "rigdrive/control/controller.hpp"

namespace rigdrive::control {

// s_w: velocity of the rotor centre along n_alpha, the direction in which the unbalance's
// reaction to a spin acceleration pushes the centre (negative) [m/s]. Pure, no parameters.
[[nodiscard]] double whirl_velocity_m_s(const StateVec& x) noexcept;

// Damping torque of the unbalance path: clamp(gain * s_w, +-torque_max) [N*m].
[[nodiscard]] double whirl_damping_torque_nm(double s_w_m_s, double gain_ns,
                                             double torque_max_nm) noexcept;

// Checks the whirl_* settings (gain >= 0, limits > 0, time constants >= 0).
[[nodiscard]] std::optional<std::string> validate_whirl(const ControllerSettings& s);

// Builds "<inner>-whirl": the inner speed law ("afhinf" or "pid") plus the damping torque,
// both inside one torque limit and one slew limit. nullptr + *error on failure.
[[nodiscard]] std::unique_ptr<Controller> make_whirl_controller(std::string_view inner_name,
                                                                const ControllerSettings& s,
                                                                std::string* error = nullptr);

}  // namespace rigdrive::control
