#include "rigdrive/control/torsion.hpp"

#include <algorithm>
#include <cmath>

#include "controllers.hpp"
#include "rigdrive/control/design.hpp"

namespace rigdrive::control {

double string_impedance_nms(double k_tor_nm_per_rad, double i1_kgm2) noexcept {
  return std::sqrt(k_tor_nm_per_rad * i1_kgm2);
}

PiGains softspeed_gains(const ControllerSettings& s) noexcept {
  const double k = s.rig.model.K_tor_nm_per_rad;
  const double i1 = s.rig.model.I1_kgm2;
  // The stick-slip frequency of a lumped string: the bit mode with the drive end held.
  const double w_s = s.softspeed_freq_rad_s > 0.0 ? s.softspeed_freq_rad_s : std::sqrt(k / i1);
  const double j_drive = 1.0 / nominal_g4(s);
  return {s.softspeed_impedance_scale * string_impedance_nms(k, i1), w_s * w_s * j_drive};
}

ControllerSettings softspeed_pid_settings(const ControllerSettings& s) noexcept {
  ControllerSettings c = s;
  const PiGains g = softspeed_gains(s);
  c.pid_kp = g.kp_nms;
  c.pid_ki = g.ki_nm_per_rad;
  return c;
}

double twist_damping_torque_nm(double alpha_dot_rad_s, double theta_dot_rad_s, double gain_nms,
                               double torque_max_nm) noexcept {
  return std::clamp(-gain_nms * (alpha_dot_rad_s - theta_dot_rad_s), -torque_max_nm, torque_max_nm);
}

std::optional<std::string> validate_torsion(const ControllerSettings& s) {
  auto nonneg = [](double v) { return std::isfinite(v) && v >= 0.0; };
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(s.softspeed_impedance_scale)) return "softspeed_impedance_scale must be > 0";
  if (!nonneg(s.softspeed_freq_rad_s)) {
    return "softspeed_freq_rad_s must be >= 0 (0 = sqrt(K_tor / I1) of the rig)";
  }
  if (!nonneg(s.torsion_gain_nms)) return "torsion_gain_nms must be >= 0";
  if (!positive(s.torsion_torque_max_nm)) return "torsion_torque_max_nm must be > 0";
  return std::nullopt;
}

std::unique_ptr<Controller> make_softspeed_controller(const ControllerSettings& s,
                                                      std::string* error) {
  if (auto err = validate_torsion(s)) {
    if (error) *error = *err;
    return nullptr;
  }
  return std::make_unique<detail::Pid>(softspeed_pid_settings(s), "pid-softspeed");
}

namespace {

// Inner speed law + twist-rate damping, the sum limited in torque and slew rate. The inner law
// keeps its own limits, so gain 0 reproduces it exactly.
class TorsionDamped final : public detail::DampedLaw {
 public:
  using DampedLaw::DampedLaw;

  ControlOutput step(const ControlInput& in) noexcept override {
    ControlOutput out;
    if (!detail::input_ok(in, out)) {
      act_.zero(in.t_s);
      return out;
    }
    const double dt = act_.dt(in.t_s);
    out = inner_->step(in);
    if (out.fault != Fault::none) {
      act_.zero(in.t_s);
      return out;
    }
    const double u_t = twist_damping_torque_nm(in.x(state::kAlphaDot), in.x(state::kThetaDot),
                                               s_.torsion_gain_nms, s_.torsion_torque_max_nm);
    const double u_raw = out.torque_nm + u_t;
    out.torque_raw_nm = u_raw;
    out.torque_nm = act_.apply(u_raw, dt, in.t_s, out.saturated);
    return out;
  }
};

}  // namespace

std::unique_ptr<Controller> make_torsion_controller(std::string_view inner_name,
                                                    const ControllerSettings& s,
                                                    std::string* error) {
  if (auto err = validate_torsion(s)) {
    if (error) *error = *err;
    return nullptr;
  }
  auto inner = make_controller(inner_name, s, error);
  if (!inner) return nullptr;
  return std::make_unique<TorsionDamped>(std::move(inner), s,
                                         std::string(inner_name) + std::string("-torsion"));
}

}  // namespace rigdrive::control
