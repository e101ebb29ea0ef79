#include "rigdrive/control/whirl.hpp"

#include <algorithm>
#include <cmath>

#include "controllers.hpp"

namespace rigdrive::control {

double whirl_velocity_m_s(const StateVec& x) noexcept {
  const double rho = x(state::kRho);
  const double beta = x(state::kAlpha) - x(state::kTheta) - x(state::kPhi);
  const double psi_dot = x(state::kThetaDot) + x(state::kPhiDot);
  return rho * psi_dot * std::cos(beta) - x(state::kRhoDot) * std::sin(beta);
}

double whirl_damping_torque_nm(double s_w_m_s, double gain_ns, double torque_max_nm) noexcept {
  return std::clamp(gain_ns * s_w_m_s, -torque_max_nm, torque_max_nm);
}

std::optional<std::string> validate_whirl(const ControllerSettings& s) {
  auto nonneg = [](double v) { return std::isfinite(v) && v >= 0.0; };
  if (!nonneg(s.whirl_gain_ns)) return "whirl_gain_ns must be >= 0";
  if (!(std::isfinite(s.whirl_torque_max_nm) && s.whirl_torque_max_nm > 0.0)) {
    return "whirl_torque_max_nm must be > 0";
  }
  if (!nonneg(s.whirl_filter_s)) return "whirl_filter_s must be >= 0 (0 = no filter)";
  if (!nonneg(s.whirl_decouple_s)) return "whirl_decouple_s must be >= 0 (0 = off)";
  if (!(std::isfinite(s.whirl_inertia_kgm2) && s.whirl_inertia_kgm2 > 0.0)) {
    return "whirl_inertia_kgm2 must be > 0";
  }
  return std::nullopt;
}

namespace {

// Inner speed law + damping torque, the sum limited in torque and slew rate. The inner law is shown
// the state minus the predicted effect of the damping's torque on the drive (angles and speeds of
// stator and rotor), so it neither fights the damping nor learns it as a disturbance
// (docs/whirl-damping.md).
class WhirlDamped final : public detail::DampedLaw {
 public:
  using DampedLaw::DampedLaw;

  ControlOutput step(const ControlInput& in) noexcept override {
    ControlOutput out;
    if (!detail::input_ok(in, out)) {
      act_.zero(in.t_s);
      clear_state();
      return out;
    }
    const double dt = act_.dt(in.t_s);
    ControlInput seen = in;
    seen.x(state::kTheta) -= d_angle_rad_;
    seen.x(state::kAlpha) -= d_angle_rad_;
    seen.x(state::kThetaDot) -= d_speed_rad_s_;
    seen.x(state::kAlphaDot) -= d_speed_rad_s_;
    const ControlOutput inner = inner_->step(seen);
    out = inner;
    out.e = in.x - inner.x_r;
    if (inner.fault != Fault::none) {
      act_.zero(in.t_s);
      clear_state();
      return out;
    }
    const double s_w = filtered_s_w(whirl_velocity_m_s(in.x), dt);
    const double u_w = whirl_damping_torque_nm(s_w, s_.whirl_gain_ns, s_.whirl_torque_max_nm);
    const double u_raw = inner.torque_nm + u_w;
    out.torque_raw_nm = u_raw;
    out.torque_nm = act_.apply(u_raw, dt, in.t_s, out.saturated);
    predict(out.torque_nm - inner.torque_nm, dt);
    return out;
  }

 private:
  void clear_state() noexcept override {
    s_w_filt_ = 0.0;
    has_filt_ = false;
    a_ = b_ = d_speed_rad_s_ = d_angle_rad_ = 0.0;
  }

  // First-order low-pass (whirl_filter_s = 0: none). A lag costs damping: see the docs.
  double filtered_s_w(double s_w, double dt) noexcept {
    if (s_.whirl_filter_s <= 0.0) return s_w;
    if (!has_filt_) {
      s_w_filt_ = s_w;
      has_filt_ = true;
    }
    s_w_filt_ += (s_w - s_w_filt_) * std::min(1.0, dt / s_.whirl_filter_s);
    return s_w_filt_;
  }

  // Drive response to the damping's share of the applied torque, u_eff = u - u_inner:
  // integral of u_eff / J, washed out twice with tau (zero at DC, so the inner law still
  // corrects any slow speed offset the damping leaves), and the matching angle.
  void predict(double u_eff_nm, double dt) noexcept {
    const double tau = s_.whirl_decouple_s;
    if (tau <= 0.0) return;
    const double k = std::min(1.0, dt / tau);
    a_ += dt * u_eff_nm / s_.whirl_inertia_kgm2 - k * a_;
    b_ += k * (a_ - b_);
    d_speed_rad_s_ = a_ - b_;
    d_angle_rad_ += dt * d_speed_rad_s_ - k * d_angle_rad_;
  }

  double s_w_filt_ = 0.0;
  bool has_filt_ = false;
  double a_ = 0.0, b_ = 0.0;
  double d_speed_rad_s_ = 0.0, d_angle_rad_ = 0.0;
};

}  // namespace

std::unique_ptr<Controller> make_whirl_controller(std::string_view inner_name,
                                                  const ControllerSettings& s, std::string* error) {
  if (auto err = validate_whirl(s)) {
    if (error) *error = *err;
    return nullptr;
  }
  // The inner law keeps its own limits (so gain 0 reproduces it exactly); the sum is limited
  // again, so the applied torque respects both limits.
  auto inner = make_controller(inner_name, s, error);
  if (!inner) return nullptr;
  return std::make_unique<WhirlDamped>(std::move(inner), s,
                                       std::string(inner_name) + std::string("-whirl"));
}

}  // namespace rigdrive::control
