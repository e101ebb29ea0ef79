#include "rigdrive/plant/plant.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "rigdrive/plant/bit_rock.hpp"
#include "rigdrive/plant/cartesian.hpp"

namespace rigdrive::plant {
namespace {

// State augmented with the five work integrals (motor, friction, damping, disturbance, bit), so
// the energy ledger is integrated with the same RK4 accuracy as the motion.
using Aug = Eigen::Matrix<double, 13, 1>;

struct StageMode {
  bool contact = false;  // lambda of eq. (11), fixed over a sub-step (smooth extension)
  ContactMode friction = ContactMode::kFree;
  double slip_sign = 0.0;  // sign of F_t while sliding
};

struct Eval {
  Aug dy;
  double f_t_n = 0.0;
};

// Where theta sits in the integrated coordinates (polar [rho theta phi alpha], Cartesian
// [x y theta alpha]).
int theta_index(const Params& p) {
  return p.polar() ? static_cast<int>(kTheta) : static_cast<int>(cart::kTh);
}

double rho_of(const Params& p, const State& y) {
  return p.polar() ? y[kRho] : std::hypot(y[cart::kX], y[cart::kY]);
}

Vec4 model_solve(const Params& p, const Vec4& q, const Vec4& f) {
  return p.polar() ? solve_mass(p, q, f) : cart::solve_mass(p, q, f);
}

double contact_normal_extended(const Params& p, double rho, bool contact) {
  return contact ? p.K_p_n_per_m * (rho - p.clearance_m()) : 0.0;
}

// Right-hand side for one fixed mode, in the model's coordinates.
Eval rhs(const Params& p, const Aug& y, double u_nm, const Vec4& dist, const StageMode& mode,
         double psi_ref) {
  const Vec4 q = y.head<4>();
  const Vec4 qd = y.segment<4>(4);
  StageTerms st = p.polar() ? stage_terms(p, q, qd, u_nm, dist, mode.contact)
                            : cart::stage_terms(p, q, qd, u_nm, dist, mode.contact, psi_ref);
  double f_t = 0.0;
  if (mode.contact && mode.friction == ContactMode::kStick) {
    f_t = (st.j.dot(st.minv_f) + st.jdot_qd_m_s2) / st.j.dot(st.minv_j);
  } else if (mode.contact && mode.friction == ContactMode::kSlip) {
    f_t = mode.slip_sign * p.mu * contact_normal_extended(p, rho_of(p, y.head<8>()), true);
  }
  // Bit torque: theta's acceleration does not involve the shell friction (F_t acts on theta and
  // phi equally in polar form, not on theta in Cartesian form), so the Karnopp rule sees the net
  // torque I1 theta_ddot of everything else.
  double t_b = 0.0;
  const int th = theta_index(p);
  if (p.bit_active()) {
    t_b = bit_torque(p, qd[th], p.I1_kgm2 * st.minv_f[th]).torque_nm;
    Vec4 e_th = Vec4::Zero();
    e_th[th] = 1.0;
    st.minv_f -= t_b * model_solve(p, q, e_th);
  }
  Eval e;
  e.f_t_n = f_t;
  e.dy.head<4>() = qd;
  e.dy.segment<4>(4) = st.minv_f - f_t * st.minv_j;
  e.dy[8] = u_nm * qd[3];  // alpha is index 3 in both coordinate sets
  e.dy[9] = -f_t * st.j.dot(qd);
  e.dy[10] = st.q_damp.dot(qd);
  e.dy[11] = st.q_dist.dot(qd);
  e.dy[12] = -t_b * qd[th];
  return e;
}

Aug rk4(const Params& p, const Aug& y, double h, double u_nm, const Vec4& dist,
        const StageMode& mode, double psi_ref) {
  const Aug k1 = rhs(p, y, u_nm, dist, mode, psi_ref).dy;
  const Aug k2 = rhs(p, y + 0.5 * h * k1, u_nm, dist, mode, psi_ref).dy;
  const Aug k3 = rhs(p, y + 0.5 * h * k2, u_nm, dist, mode, psi_ref).dy;
  const Aug k4 = rhs(p, y + h * k3, u_nm, dist, mode, psi_ref).dy;
  return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

std::string fmt_error(const char* what, double t_s, double rho_m) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s at t=%.9g s (rho=%.3g m)", what, t_s, rho_m);
  return buf;
}

// Sub-step bound at the state y (model coordinates).
// Polar: angle advance (orbit, spin, beta), relative radial change. Cartesian: spin angles and
// the orbit angle with |v| / max(rho, floor) as its rate (bounded on the axis), and steps per
// radian of the lateral stiffness when the paper's bending term makes it large (K_t phi^2).
// Both: steps per radian of the contact oscillation while in contact.
double step_bound_s(const Params& p, const IntegratorOptions& o, const State& y, bool contact) {
  double h = o.max_substep_s;
  if (p.polar()) {
    const double rho = y[kRho];
    const double rhod = y[kRhoDot];
    const double thd = y[kThetaDot];
    const double phd = y[kPhiDot];
    const double ald = y[kAlphaDot];
    const double psid = thd + phd;
    const double rate = std::max(
        {std::abs(thd), std::abs(phd), std::abs(ald), std::abs(psid), std::abs(ald - psid)});
    if (rate * h > o.max_angle_rad) h = o.max_angle_rad / rate;
    if (std::abs(rhod) * h > o.max_rho_fraction * rho)
      h = o.max_rho_fraction * rho / std::abs(rhod);
  } else {
    const double rho = std::hypot(y[cart::kX], y[cart::kY]);
    const double v = std::hypot(y[cart::kXd], y[cart::kYd]);
    const double orbit = v / std::max(rho, o.cartesian_rho_floor_m);
    const double rate = std::max(
        {std::abs(y[cart::kThd]), std::abs(y[cart::kAld]), orbit, std::abs(y[cart::kAld]) + orbit});
    if (rate * h > o.max_angle_rad) h = o.max_angle_rad / rate;
  }
  if (contact) {
    const double omega_c = std::sqrt(p.K_p_n_per_m / p.total_mass_kg());
    h = std::min(h, 1.0 / (o.contact_steps_per_rad * omega_c));
  }
  return h;
}

// The paper's bending term is a radial spring of stiffness K_t phi^2 once phi has wound up
// (phi = 300 rad: 2.4e6 N/m, more than the shell's K_p): the same steps per radian of that
// oscillation as of the contact one. (The polar model follows it through its angle bounds.)
double bending_stiffness_bound_s(const Params& p, const IntegratorOptions& o, double phi) {
  const double omega = std::sqrt(p.K_t_n_per_m * phi * phi / p.total_mass_kg());
  return omega > 0.0 ? 1.0 / (o.contact_steps_per_rad * omega) : o.max_substep_s;
}

}  // namespace

Plant::Plant(const Params& params, const State& x0, const IntegratorOptions& options)
    : params_(params), options_(options), x_(x0) {
  if (params_.polar()) {
    y_ = x0;
  } else {
    y_ = cart::from_polar(x0);
    psi_ = x0[kTheta] + x0[kPhi];
  }
  e0_j_ = energy_j();
  // Starting in contact is not an impact (impacts count entries into contact).
  if (x0[kRho] > params_.clearance_m()) mode_ = ContactMode::kSlip;
  stats_.min_rho_m = x0[kRho];
}

std::optional<std::string> Plant::set_param_now(std::string_view name, double value) {
  if (name == "lateral_polar") {
    return std::string("lateral_polar cannot change during a run (the coordinates are fixed)");
  }
  Params trial = params_;
  if (auto err = set_param(trial, name, value)) return err;
  params_ = trial;
  return std::nullopt;
}

void Plant::sync_polar() {
  if (params_.polar()) {
    x_ = y_;
  } else {
    x_ = cart::to_polar(y_, psi_);
  }
}

double Plant::energy_j() const {
  const Vec4 q = positions(y_);
  if (params_.polar()) {
    return kinetic_energy_j(params_, q, velocities(y_)) + potential_energy_j(params_, q);
  }
  return cart::kinetic_energy_j(params_, q, velocities(y_)) +
         cart::potential_energy_j(params_, q, psi_);
}

double Plant::bit_torque_nm() const {
  if (!params_.bit_active()) return 0.0;
  const Vec4 q = positions(y_);
  const Vec4 qd = velocities(y_);
  const bool contact = x_[kRho] > params_.clearance_m();
  const StageTerms st =
      params_.polar() ? stage_terms(params_, q, qd, last_u_nm_, disturbance_, contact)
                      : cart::stage_terms(params_, q, qd, last_u_nm_, disturbance_, contact, psi_);
  const int th = theta_index(params_);
  return bit_torque(params_, qd[th], params_.I1_kgm2 * st.minv_f[th]).torque_nm;
}

ContactInfo Plant::contact() const {
  // The contact force and the friction rule are coordinate-invariant; evaluated on the polar
  // state (rho > delta > 0 in contact).
  ContactInfo c;
  const Vec4 q = positions(x_);
  const Vec4 qd = velocities(x_);
  c.in_contact = q[kRho] > params_.clearance_m();
  c.f_normal_n = normal_force_n(params_, q[kRho]);
  c.v_rel_m_s = relative_velocity_m_s(params_, q, qd);
  if (c.in_contact && q[kRho] > 0.0) {
    const Vec4 f = free_forces(params_, q, qd, last_u_nm_, disturbance_);
    const auto d = friction_rule(true, c.v_rel_m_s, stick_force_n(params_, q, qd, f), c.f_normal_n,
                                 params_.mu, options_.v_stick_m_s);
    c.mode = d.mode;
    c.f_tangential_n = d.tangential_force_n;
  }
  return c;
}

// Tangential impulse P that brings V_rel to zero (|P| <= max_impulse): dq_dot = -M^-1 J' P.
// It removes kinetic energy (-V_rel^2 / (2 J M^-1 J') at full size); booked as friction work.
void Plant::apply_stick_impulse(double max_impulse_ns) {
  const Params& p = params_;
  const Vec4 q = positions(y_);
  Vec4 qd = velocities(y_);
  const Vec4 j = p.polar() ? slip_jacobian(p, q) : cart::slip_jacobian(p, q);
  const Vec4 minv_j = model_solve(p, q, j);
  const double v_rel = j.dot(qd);
  double impulse = v_rel / j.dot(minv_j);
  impulse = std::clamp(impulse, -max_impulse_ns, max_impulse_ns);
  const auto kin = [&](const Vec4& v) {
    return p.polar() ? kinetic_energy_j(p, q, v) : cart::kinetic_energy_j(p, q, v);
  };
  const double t_before = kin(qd);
  qd -= impulse * minv_j;
  y_.tail<4>() = qd;
  work_.friction_j += kin(qd) - t_before;
  sync_polar();
}

struct Plant::Substep {
  StageMode mode;   // mode.contact: the region of the whole sub-step
  double g0 = 0.0;  // rho - delta at its start
  Aug y;            // start: the state and zero work integrals
  Aug y1;           // end
  double h = 0.0;   // length [s]
};

// Region: in contact if penetrating, or at the boundary (located event) and moving out; in
// contact, the friction rule decides stick or slip (after re-zeroing a numerically drifting
// V_rel with a bounded impulse).
void Plant::choose_mode(double motor_torque_nm, Substep& s) {
  const Params& p = params_;
  s.g0 = x_[kRho] - p.clearance_m();
  const double g0 = s.g0;
  const bool contact =
      g0 > options_.event_tol_m || (std::abs(g0) <= options_.event_tol_m && x_[kRhoDot] > 0.0);
  if (contact && mode_ == ContactMode::kFree) ++stats_.impacts;
  s.mode.contact = contact;
  if (contact) {
    double v_rel = relative_velocity_m_s(p, positions(x_), velocities(x_));
    const double f_n = std::max(0.0, p.K_p_n_per_m * g0);
    if (v_rel != 0.0 && std::abs(v_rel) <= options_.v_stick_m_s) {
      apply_stick_impulse(p.mu * f_n * options_.max_substep_s);  // re-zero numerical drift
      v_rel = relative_velocity_m_s(p, positions(x_), velocities(x_));
    }
    const Vec4 q = positions(x_);
    const Vec4 f = free_forces(p, q, velocities(x_), motor_torque_nm, disturbance_);
    const auto dec = friction_rule(true, v_rel, stick_force_n(p, q, velocities(x_), f), f_n, p.mu,
                                   options_.v_stick_m_s);
    s.mode.friction = dec.mode;
    s.mode.slip_sign = dec.tangential_force_n >= 0.0 ? 1.0 : -1.0;
  }
  mode_ = s.mode.friction;
}

// The step within the bounds at both of its ends (rejected and retried shorter otherwise);
// an error when it would have to be shorter than the minimum.
std::optional<std::string> Plant::integrate(double remaining_s, double motor_torque_nm,
                                            Substep& s) {
  const Params& p = params_;
  const bool contact = s.mode.contact;
  double h_bound = step_bound_s(p, options_, y_, contact);
  if (!p.polar() && !p.chord_bending()) {
    h_bound = std::min(h_bound, bending_stiffness_bound_s(p, options_, x_[kPhi]));
  }
  if (h_bound < options_.min_substep_s) {
    return fmt_error(
        "sub-step underflow (orbit through the axis: the polar model is singular at rho=0)", t_s_,
        x_[kRho]);
  }
  // Split the rest of the period evenly rather than leave a sliver.
  double h = remaining_s <= h_bound ? remaining_s
                                    : (remaining_s < 2.0 * h_bound ? 0.5 * remaining_s : h_bound);
  s.y.head<8>() = y_;
  s.y.tail<5>().setZero();
  int retries = 0;
  for (;;) {
    if (h < options_.min_substep_s) {
      return fmt_error(p.polar() ? "step rejected down to the minimum (rho would reach 0: the "
                                   "polar model is singular on the axis)"
                                 : "step rejected down to the minimum (non-finite state)",
                       t_s_, x_[kRho]);
    }
    s.y1 = rk4(p, s.y, h, motor_torque_nm, disturbance_, s.mode, psi_);
    if (s.y1.allFinite() && (!p.polar() || s.y1[kRho] > 0.0)) {
      // The bounds hold at the end too (rates grow fast towards the axis), else retry.
      const double h_end = step_bound_s(p, options_, s.y1.head<8>(), contact);
      if (h <= 1.5 * h_end || ++retries > 4) break;
      ++stats_.rejected;
      h = h_end;
      continue;
    }
    ++stats_.rejected;
    h *= 0.25;
  }
  s.h = h;
  return std::nullopt;
}

// Contact switch inside the step: shrink the step onto rho = delta (regula falsi, Illinois).
void Plant::locate_contact_switch(double motor_torque_nm, Substep& s) {
  const Params& p = params_;
  const double delta = p.clearance_m();
  const double g1 = rho_of(p, s.y1.head<8>()) - delta;
  const bool crossed = s.mode.contact ? g1 < -options_.event_tol_m : g1 > options_.event_tol_m;
  if (!crossed || !options_.locate_contact) return;
  double ha = 0.0;
  double ga = s.g0;
  double hb = s.h;
  double gb = g1;
  int side = 0;
  for (int it = 0; it < 30; ++it) {
    const double hc = hb - gb * (hb - ha) / (gb - ga);
    const Aug yc = rk4(p, s.y, hc, motor_torque_nm, disturbance_, s.mode, psi_);
    const double gc = rho_of(p, yc.head<8>()) - delta;
    s.h = hc;
    s.y1 = yc;
    if (std::abs(gc) <= options_.event_tol_m) break;
    if ((gc > 0.0) == (gb > 0.0)) {
      hb = hc;
      gb = gc;
      if (side == -1) ga *= 0.5;
      side = -1;
    } else {
      ha = hc;
      ga = gc;
      if (side == 1) gb *= 0.5;
      side = 1;
    }
  }
  ++stats_.contact_events;
}

// The sub-step's end becomes the state; its work and time are booked.
void Plant::accept(const Substep& s, double t_end_s, double& remaining_s) {
  y_ = s.y1.head<8>();
  if (!params_.polar()) psi_ = cart::nearest_branch(psi_, y_[cart::kX], y_[cart::kY]);
  sync_polar();
  work_.motor_j += s.y1[8];
  work_.friction_j += s.y1[9];
  work_.damping_j += s.y1[10];
  work_.disturbance_j += s.y1[11];
  work_.bit_j += s.y1[12];
  if (s.mode.contact) stats_.contact_time_s += s.h;
  ++stats_.substeps;
  stats_.min_rho_m = std::min(stats_.min_rho_m, x_[kRho]);
  remaining_s -= s.h;
  t_s_ = remaining_s > 0.0 ? t_end_s - remaining_s : t_end_s;
}

// Sliding reversed within the step: Coulomb friction would have stuck at V_rel = 0, so remove
// the overshoot with a bounded (dissipative) tangential impulse.
void Plant::remove_slip_overshoot(const Substep& s) {
  if (!s.mode.contact || s.mode.friction != ContactMode::kSlip) return;
  const Params& p = params_;
  const double v1 = relative_velocity_m_s(p, positions(x_), velocities(x_));
  if (v1 * s.mode.slip_sign < 0.0) {
    const double f_n = std::max(0.0, p.K_p_n_per_m * (x_[kRho] - p.clearance_m()));
    apply_stick_impulse(p.mu * f_n * s.h);
    ++stats_.stick_events;
  }
}

// The bit slid through theta_dot = 0 within the step (the Karnopp band is narrower than one
// step's speed change): it would have stuck there, so remove the reversal with an impulse on
// theta alone, bounded by the static torque times h. It only removes kinetic energy; booked as
// bit work.
void Plant::stop_bit_reversal(const Substep& s) {
  const Params& p = params_;
  if (!p.bit_active()) return;
  const int th = theta_index(p);
  const double w0 = s.y[4 + th];
  const double w1 = y_[4 + th];
  if (!(std::abs(w0) > p.bit_stick_band_rad_s) || !(w0 * w1 < 0.0)) return;
  const Vec4 q = positions(y_);
  Vec4 qd = velocities(y_);
  Vec4 e_th = Vec4::Zero();
  e_th[th] = 1.0;
  const Vec4 minv_e = model_solve(p, q, e_th);
  double impulse = w1 / minv_e[th];
  const double max_impulse = bit_static_torque_nm(p) * s.h;
  impulse = std::clamp(impulse, -max_impulse, max_impulse);
  const auto kin = [&](const Vec4& v) {
    return p.polar() ? kinetic_energy_j(p, q, v) : cart::kinetic_energy_j(p, q, v);
  };
  const double t_before = kin(qd);
  qd -= impulse * minv_e;
  y_.tail<4>() = qd;
  work_.bit_j += kin(qd) - t_before;
  ++stats_.bit_stick_events;
  sync_polar();
}

Status Plant::advance(double dt_s, double motor_torque_nm) {
  if (!(dt_s > 0.0) || !std::isfinite(dt_s)) {
    return Status::error("advance: control period must be finite and > 0");
  }
  if (!std::isfinite(motor_torque_nm)) return Status::error("advance: motor torque is not finite");
  last_u_nm_ = motor_torque_nm;
  const double t_end = t_s_ + dt_s;
  double remaining = dt_s;
  while (remaining > 0.0) {
    if (params_.polar() && !(x_[kRho] > 0.0)) {
      return Status::error(
          fmt_error("rho <= 0: the polar model is singular on the axis", t_s_, x_[kRho]));
    }
    Substep s;
    choose_mode(motor_torque_nm, s);
    if (auto err = integrate(remaining, motor_torque_nm, s)) return Status::error(std::move(*err));
    locate_contact_switch(motor_torque_nm, s);
    accept(s, t_end, remaining);
    remove_slip_overshoot(s);
    stop_bit_reversal(s);
    if (!s.mode.contact) mode_ = ContactMode::kFree;
  }
  return Status::good();
}

}  // namespace rigdrive::plant
