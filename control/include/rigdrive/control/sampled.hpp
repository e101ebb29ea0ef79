// The law designed for the period it runs at (docs/control.md, "Design for the period").
//
// The actuated channel of the rig is the torsion pair: stator I1 (theta) and rotor J = 1/g4
// (alpha) joined by the spring K_tor, the torque acting on alpha. Sampled with a zero-order hold
// at the loop period T and a transport delay tau in [0, T] (sensor sample at SYNC -> torque
// applied), it is
//   z[k+1] = Phi z[k] + G_now u[k] + G_prev u[k-1],   z = [e_theta e_alpha e_theta_dot e_alpha_dot]
// The sampled design solves the discrete Riccati equation of that model (LQ cost sampled at T);
// check_loop() closes any controller's linearisation around it and measures what would hold.
// Construction-time only: everything here may allocate.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>

#include "rigdrive/control/controller.hpp"

namespace rigdrive::control {

using Vec4Row = Eigen::Matrix<double, 1, 4>;

struct TorsionModel {
  double i1_kgm2 = 0.0;           // stator inertia
  double j_kgm2 = 0.0;            // rotor inertia seen by the torque, 1 / g4
  double k_tor_nm_per_rad = 0.0;  // torsion spring
};
// From the rig the controller believes in (s.rig).
[[nodiscard]] TorsionModel nominal_torsion(const ControllerSettings& s);

struct SampledPlant {
  Eigen::Matrix4d phi = Eigen::Matrix4d::Identity();
  Eigen::Vector4d g_now = Eigen::Vector4d::Zero();   // input applied during [tau, T)
  Eigen::Vector4d g_prev = Eigen::Vector4d::Zero();  // previous input, still applied in [0, tau)
};
// Zero-order hold at period_s with delay_s in [0, period_s].
[[nodiscard]] SampledPlant sample_torsion(const TorsionModel& m, double period_s, double delay_s);

// X = A^T X A - A^T X B (R + B^T X B)^-1 B^T X A + Q (structure-preserving doubling). nullopt if
// it does not converge or the residual is not small.
[[nodiscard]] std::optional<Eigen::MatrixXd> solve_dare(const Eigen::MatrixXd& a,
                                                        const Eigen::MatrixXd& b,
                                                        const Eigen::MatrixXd& q,
                                                        const Eigen::MatrixXd& r);

// Gains of the sampled design for the configured period and delay.
struct SampledDesign {
  Vec4Row k_state = Vec4Row::Zero();  // N*m per [rad, rad, rad/s, rad/s] of z
  double k_prev = 0.0;                // N*m per N*m of the previous feedback torque (delay state)
  Vec4Row s_row = Vec4Row::Zero();    // s = s_row z: B^T P z, the analogue of the paper's B^T P e
  double boundary_layer = 0.0;        // of the switching term, sized so it cannot chatter
  double r_torque = 0.0;              // the torque weight that met the margins
  int r_doublings = 0;                // r_torque = lq_r_torque * 2^r_doublings (negative: halved)
  std::optional<std::string> error;
};
[[nodiscard]] SampledDesign design_sampled(const ControllerSettings& s);

// A controller's linearisation on z: c[k+1] = a c[k] + b z[k], u[k] = c_out c[k] + d z[k].
struct LinearController {
  Eigen::MatrixXd a, b, c_out, d;
};
// nullopt for a controller without feedback ("none") or an unknown name. Whirl variants: their
// inner law (the whirl path acts on the lateral states, outside this model: docs/control.md).
// Defined with the controller registry (factory.cpp): one entry per controller says how it is
// built and how it is linearised.
[[nodiscard]] std::optional<LinearController> linearise(std::string_view name,
                                                        const ControllerSettings& s);

// What the check needs to know of a controller, from its registry entry.
struct ControllerTraits {
  bool feedback = false;        // false: open loop, nothing to check
  bool sampled_design = false;  // its base law's gains come from design_sampled()
  bool needs_lateral = false;   // it acts on the rotor's lateral motion (rho)
  // It uses the bit end's theta or theta-dot (the stator encoder). false: pid, pid-softspeed and
  // none, which act on the drive's own alpha-dot alone and run on a rig without that encoder.
  bool needs_stator = false;
};
[[nodiscard]] std::optional<ControllerTraits> controller_traits(std::string_view name);
// s with the rig's defaults and the named variant's fixed settings (those of its base law).
[[nodiscard]] ControllerSettings prepared_settings(std::string_view name,
                                                   const ControllerSettings& s);

// The laws' linearisations, from resolved and prepared settings: PI on the rotor speed with D on
// the measurement; the afhinf family (paper gains held over the period, or the sampled design
// with its switching layer and Theta_f adaptation; nullopt if the sampled design fails).
[[nodiscard]] LinearController pid_linear(const ControllerSettings& s);
[[nodiscard]] std::optional<LinearController> afhinf_linear(const ControllerSettings& s);

// Margins required by check_loop (and a little more targeted by the sampled design).
inline constexpr double kMinGainMarginDb = 6.0;
inline constexpr double kMinPhaseMarginDeg = 30.0;

// The sampling rule: a loop is checked only where the torsion mode w_t is sampled at least
// 2 pi / 2 = 3.1 times per cycle (w_t T <= 2 rad per period). Beyond it the ZOH and the half
// period of delay lag the mode by w_t T rad (> 115 deg), and the family study (docs/rigs.md)
// found designs the linear check accepts that ring or run away offline from w_t T = 2.46 up.
inline constexpr double kMaxTorsionRadPerPeriod = 2.0;

struct LoopMargins {
  double spectral_radius = 0.0;
  double min_damping_ratio = 0.0;    // least zeta of the closed-loop poles (s = ln z / T)
  double gain_margin_up_db = 0.0;    // gain increase at the actuator that keeps it stable
  double gain_margin_down_db = 0.0;  // gain decrease that keeps it stable
  double phase_margin_deg = 0.0;     // at the loop break at the actuator (180 if |L| never 1)
  [[nodiscard]] double gain_margin_db() const noexcept {
    return gain_margin_up_db < gain_margin_down_db ? gain_margin_up_db : gain_margin_down_db;
  }
  [[nodiscard]] bool stable() const noexcept { return spectral_radius < 1.0; }
  [[nodiscard]] bool holds() const noexcept {
    return stable() && gain_margin_db() >= kMinGainMarginDb &&
           phase_margin_deg >= kMinPhaseMarginDeg;
  }
};
// The sampled closed loop of the plant and a linear controller at period_s / delay_s.
// skip_phase_below_gm_db: when the gain margin is already below it, the phase margin (the
// costly part) is not computed and left 0.
[[nodiscard]] LoopMargins loop_margins(const TorsionModel& m, double period_s, double delay_s,
                                       const LinearController& c,
                                       double skip_phase_below_gm_db = -1e300);

// The transport delay the design and the check assume: delay_s + delay_periods * period_s,
// within [0, period_s].
[[nodiscard]] double design_delay_s(const ControllerSettings& s) noexcept;

struct LoopCheck {
  bool applicable = false;  // false: no feedback to check (open loop)
  double period_s = 0.0;
  double delay_s = 0.0;
  LoopMargins margins;
  // The same controller when the real delay is 0 or a whole period (the range a loop has):
  // stability at 0 is required (ok), the margins there and the whole period are reported.
  LoopMargins margins_no_delay, margins_period_delay;
  double longest_period_s = 0.0;  // longest period (same delay fraction) that holds; 0 = none
  bool ok = true;
  std::string message;  // names T, the spectral radius, the margins and the longest period
};
// find_longest: also scan periods for longest_period_s (a few hundred ms of CPU).
[[nodiscard]] LoopCheck check_loop(std::string_view name, const ControllerSettings& s,
                                   bool find_longest = true);

}  // namespace rigdrive::control
