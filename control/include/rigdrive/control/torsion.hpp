// Torsional (stick-slip) damping of the drill string (issue 14, docs/stick-slip.md).
//
// Two ways to keep the bit turning:
// - pid-softspeed: the industry's SoftSpeed idea (Kyllingstad & Nessjoen 2009) from its published
//   recipe: a PI speed loop on the drive (alpha_dot) whose P gain matches the string's
//   characteristic impedance, so a torsional wave arriving at the top is absorbed instead of
//   reflected, and whose I gain tunes the drive's inertia against the integral "spring" to the
//   stick-slip frequency, where the drive's reactance then cancels. Surface measurements only.
//   For this lumped rig (stator I1 on the spring K_tor) the impedance is sqrt(K_tor I1) (= K/w
//   = I1 w at the bit mode w_s = sqrt(K_tor / I1)), and kp = scale * sqrt(K_tor I1),
//   ki = w_s^2 J with J = 1/g4 the rotor inertia.
// - <inner>-torsion: the inner speed law plus twist-rate damping u_t = -c (alpha_dot - theta_dot),
//   theta_dot from the stator (bit-end) encoder, which a surface-only drive does not have. It
//   is a damper across the torsion spring that reacts on the rotor only; it leaves the rigid
//   rotation (alpha_dot = theta_dot) alone.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "rigdrive/control/controller.hpp"

namespace rigdrive::control {

struct PiGains {
  double kp_nms = 0.0;         // N*m per rad/s
  double ki_nm_per_rad = 0.0;  // N*m per rad
};

// Characteristic impedance of the lumped string, sqrt(K_tor I1) [N*m*s/rad].
[[nodiscard]] double string_impedance_nms(double k_tor_nm_per_rad, double i1_kgm2) noexcept;

// SoftSpeed gains from the rig and softspeed_* (freq 0 = sqrt(K_tor / I1)).
[[nodiscard]] PiGains softspeed_gains(const ControllerSettings& s) noexcept;

// pid settings with pid_kp / pid_ki replaced by softspeed_gains(s) (pid_kd, ff as configured).
[[nodiscard]] ControllerSettings softspeed_pid_settings(const ControllerSettings& s) noexcept;

// Twist-rate damping torque clamp(-gain (alpha_dot - theta_dot), +-torque_max) [N*m].
[[nodiscard]] double twist_damping_torque_nm(double alpha_dot_rad_s, double theta_dot_rad_s,
                                             double gain_nms, double torque_max_nm) noexcept;

// Checks softspeed_* and torsion_* settings; the error names the key.
[[nodiscard]] std::optional<std::string> validate_torsion(const ControllerSettings& s);

[[nodiscard]] std::unique_ptr<Controller> make_softspeed_controller(const ControllerSettings& s,
                                                                    std::string* error = nullptr);
// "<inner>-torsion": inner law + twist damping inside one torque and one slew limit.
[[nodiscard]] std::unique_ptr<Controller> make_torsion_controller(std::string_view inner_name,
                                                                  const ControllerSettings& s,
                                                                  std::string* error = nullptr);

}  // namespace rigdrive::control
