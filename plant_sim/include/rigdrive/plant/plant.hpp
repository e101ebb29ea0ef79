#pragma once
// Time integration of the drill-string model: one call of advance() integrates one control
// period with adaptive RK4 sub-steps (bounded by angle, radial and contact-dynamics limits),
// locating contact switches, with the stick-slip friction of dynamics.hpp. docs/model.md has
// the convergence study behind the default bounds.

#include <optional>
#include <string>

#include "rigdrive/plant/dynamics.hpp"
#include "rigdrive/common/rig.hpp"
#include "rigdrive/plant/params.hpp"

namespace rigdrive::plant {

struct IntegratorOptions {
  double max_substep_s = 1e-3;      // upper bound of one RK4 sub-step
  double max_angle_rad = 0.015;     // max advance of any angle (theta, phi, alpha, psi, beta)
  double max_rho_fraction = 0.015;  // polar: max |rho_dot| h / rho (orbits close to the axis)
  // Cartesian: the orbit-angle bound uses |v| / max(rho, this) as the rate (regular on the axis;
  // the passage itself is resolved to about this length).
  double cartesian_rho_floor_m = 1e-6;
  double contact_steps_per_rad = 20;  // in contact: h <= 1 / (this * sqrt(K_p / (m + m_b)))
  double min_substep_s = 1e-12;       // below this the step is declared singular (error)
  double event_tol_m = 1e-10;         // contact switch located to |rho - delta| <= this
  double v_stick_m_s = 1e-7;          // |V_rel| below this counts as V_rel = 0
  bool locate_contact = true;         // false: take the step through the switch (for studies)
};

// Result of advance(): ok, or the reason the integration stopped (state left unchanged at the
// last good sub-step; time_s() tells where).
struct Status {
  bool ok = true;
  std::string message;
  static Status good() { return {}; }
  static Status error(std::string msg) { return {false, std::move(msg)}; }
};

struct ContactInfo {
  bool in_contact = false;
  ContactMode mode = ContactMode::kFree;
  double f_normal_n = 0.0;      // eq. (12)
  double f_tangential_n = 0.0;  // F_t (convention of friction_forces())
  double v_rel_m_s = 0.0;
};

// Accumulated work done on the system since construction [J]. Energy balance:
// E(t) - E(0) = motor + friction + damping + disturbance (up to integration error).
struct WorkLedger {
  double motor_j = 0.0;        // integral of u * alpha_dot
  double friction_j = 0.0;     // integral of -F_t V_rel, plus sticking impulses (<= 0)
  double damping_j = 0.0;      // viscous damping (<= 0)
  double disturbance_j = 0.0;  // external disturbance
  double bit_j = 0.0;          // bit-rock torque on theta (<= 0)
  [[nodiscard]] double total_j() const {
    return motor_j + friction_j + damping_j + disturbance_j + bit_j;
  }
};

struct IntegratorStats {
  long substeps = 0;        // accepted RK4 sub-steps
  long rejected = 0;        // retried sub-steps (rho <= 0 or non-finite trial)
  long contact_events = 0;  // located contact switches (entries + exits)
  long impacts = 0;         // entries into contact
  long stick_events = 0;    // slip -> stick transitions (sticking impulses)
  double contact_time_s = 0.0;
  double min_rho_m = 0.0;     // smallest rho seen at a sub-step boundary
  long bit_stick_events = 0;  // bit slip -> stick (theta_dot reversal removed by an impulse)
};

// A rig's initial state: at rest, the rotor centre at its reference radius (the paper's
// 0.019 m; on the axis without lateral motion).
[[nodiscard]] inline State initial_state(const rig::Rig& r) {
  State x = State::Zero();
  x[kRho] = rig::reference_rho_m(r);
  return x;
}

class Plant {
 public:
  Plant(const Params& params, const State& x0, const IntegratorOptions& options = {});

  // Integrates [t, t + dt_s] with the motor torque held constant. Error (and no NaN) if the
  // state stops being finite, or, in the polar model (lateral_polar = 1), if rho reaches 0.
  Status advance(double dt_s, double motor_torque_nm);

  // The polar state (derived from the Cartesian one by default; docs/model.md section 2a).
  [[nodiscard]] const State& state() const { return x_; }
  // Bit-rock torque T_b at the current state with the last motor torque (0 when the bit is off).
  [[nodiscard]] double bit_torque_nm() const;
  [[nodiscard]] double last_torque_nm() const { return last_u_nm_; }
  [[nodiscard]] double time_s() const { return t_s_; }
  [[nodiscard]] const Params& params() const { return params_; }
  [[nodiscard]] const IntegratorOptions& options() const { return options_; }
  [[nodiscard]] ContactInfo contact() const;
  [[nodiscard]] double energy_j() const;  // T + V
  [[nodiscard]] double initial_energy_j() const { return e0_j_; }
  [[nodiscard]] const WorkLedger& work() const { return work_; }
  [[nodiscard]] const IntegratorStats& stats() const { return stats_; }

  // External disturbance torque on the rotor (alpha), or a full generalised disturbance d
  // (eq. 16, components on rho, theta, phi, alpha). Held until changed.
  void set_disturbance_torque(double torque_nm) { disturbance_ = Vec4(0, 0, 0, torque_nm); }
  void set_disturbance(const Vec4& d) { disturbance_ = d; }
  // Changes one parameter during the run (e.g. a weight-on-bit step), by the names of
  // set_param(). The coordinates (lateral_polar) are fixed at construction. Not for the RT path
  // of a controller: it allocates its error message.
  [[nodiscard]] std::optional<std::string> set_param_now(std::string_view name, double value);
  [[nodiscard]] const Vec4& disturbance() const { return disturbance_; }

 private:
  // One RK4 sub-step of advance(): its contact region and friction mode, the start and end
  // states with the work integrals, and its length (defined in plant.cpp).
  struct Substep;
  // The phases of one sub-step, in order.
  void choose_mode(double motor_torque_nm, Substep& s);
  [[nodiscard]] std::optional<std::string> integrate(double remaining_s, double motor_torque_nm,
                                                     Substep& s);
  void locate_contact_switch(double motor_torque_nm, Substep& s);
  void accept(const Substep& s, double t_end_s, double& remaining_s);
  void remove_slip_overshoot(const Substep& s);
  void apply_stick_impulse(double max_impulse_ns);
  void stop_bit_reversal(const Substep& s);
  void sync_polar();

  Params params_;
  IntegratorOptions options_;
  State y_;           // integrated state: Cartesian [x y theta alpha ...] or polar
  double psi_ = 0.0;  // unwrapped orbit angle theta + phi (Cartesian model)
  State x_;           // polar state, derived from y_
  double t_s_ = 0.0;
  double e0_j_ = 0.0;
  Vec4 disturbance_ = Vec4::Zero();
  WorkLedger work_;
  IntegratorStats stats_;
  ContactMode mode_ = ContactMode::kFree;  // friction mode of the last sub-step
  double last_u_nm_ = 0.0;
};

}  // namespace rigdrive::plant
