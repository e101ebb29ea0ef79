#include "controllers.hpp"

#include <algorithm>
#include <cmath>

#include "rigdrive/control/kernels.hpp"

namespace rigdrive::control::detail {

double Actuator::dt(double t_s) const noexcept {
  if (!has_last_) return period_s_;
  const double d = t_s - last_t_s_;
  return std::clamp(d, 0.0, 10.0 * period_s_);
}

double Actuator::apply(double u_raw_nm, double dt_s, double t_s, bool& saturated) noexcept {
  double u = std::clamp(u_raw_nm, -limit_nm_, limit_nm_);
  saturated = u != u_raw_nm;
  if (slew_nm_s_ > 0.0) {
    const double prev = has_last_ ? last_u_nm_ : 0.0;
    const double step = slew_nm_s_ * dt_s;
    const double lim = std::clamp(u, prev - step, prev + step);
    saturated = saturated || lim != u;
    u = lim;
  }
  has_last_ = true;
  last_t_s_ = t_s;
  last_u_nm_ = u;
  return u;
}

void Actuator::zero(double t_s) noexcept {
  last_u_nm_ = 0.0;
  if (std::isfinite(t_s)) {
    last_t_s_ = t_s;
    has_last_ = true;
  }
}

bool input_ok(const ControlInput& in, ControlOutput& out) noexcept {
  if (std::isfinite(in.t_s) && in.x.allFinite()) return true;
  out = ControlOutput{};
  out.fault = Fault::non_finite_input;
  return false;
}

ControlOutput OpenLoop::step(const ControlInput& in) noexcept {
  ControlOutput out;
  if (!input_ok(in, out)) {
    act_.zero(in.t_s);
    return out;
  }
  const Reference r = ref_.at(in.t_s);
  out.x_r = r.x_r;
  out.e = in.x - r.x_r;
  out.torque_raw_nm = torque_nm_;
  out.torque_nm = act_.apply(torque_nm_, act_.dt(in.t_s), in.t_s, out.saturated);
  return out;
}

void Pid::reset() noexcept {
  act_.reset();
  integral_nm_ = 0.0;
  last_speed_ = 0.0;
  has_last_ = false;
}

ControlOutput Pid::step(const ControlInput& in) noexcept {
  ControlOutput out;
  if (!input_ok(in, out)) {
    act_.zero(in.t_s);
    return out;
  }
  const double dt = act_.dt(in.t_s);
  const Reference r = ref_.at(in.t_s);
  out.x_r = r.x_r;
  out.e = in.x - r.x_r;
  // Rotor speed loop on alpha_dot (the motor acts on alpha): PI on the error, D on the
  // measurement (no derivative kick at set-point changes), acceleration feed-forward.
  const double speed = in.x(state::kAlphaDot);
  const double err = r.x_r(state::kAlphaDot) - speed;
  const double deriv = (has_last_ && dt > 0.0) ? (speed - last_speed_) / dt : 0.0;
  last_speed_ = speed;
  has_last_ = true;
  const double u_pd =
      s_.pid_kp * err - s_.pid_kd * deriv + s_.pid_inertia_ff * r.xdd_r(state::kAlpha);
  const double u_raw = u_pd + integral_nm_;
  out.torque_raw_nm = u_raw;
  out.torque_nm = act_.apply(u_raw, dt, in.t_s, out.saturated);
  // Conditional integration (anti-windup): do not integrate further into the limit.
  const bool pushing_out = out.saturated && ((u_raw > out.torque_nm && err > 0.0) ||
                                             (u_raw < out.torque_nm && err < 0.0));
  if (!pushing_out) {
    integral_nm_ = std::clamp(integral_nm_ + s_.pid_ki * err * dt, -s_.pid_integral_limit_nm,
                              s_.pid_integral_limit_nm);
  }
  return out;
}

AfHinf::AfHinf(const ControllerSettings& s, const Mat8& p, const SampledDesign& sampled,
               std::string name)
    : s_(s),
      name_(std::move(name)),
      basis_(s.ranges, s.fuzzy_sets, s.fuzzy_width),
      ref_(s),
      act_(s),
      rules_(basis_.size()),
      k_(gain_matrix(s)),
      btp_(b_matrix().transpose() * p),
      sampled_(sampled),
      g4_nominal_(nominal_g4(s)),
      feedforward_inertia_kgm2_(s.rig.model.I1_kgm2 + 1.0 / g4_nominal_),
      xi_(static_cast<std::size_t>(rules_)),
      theta_f_(static_cast<std::size_t>(rules_) * 4),
      theta_g_(static_cast<std::size_t>(rules_) * 4) {
  const double rinv = 1.0 / (s.r_scale * s.rho_att * s.rho_att);
  const double sign = s.law == LawVariant::proof ? -1.0 : 1.0;
  uh_gain_ = sign * rinv / (2.0 * (1.0 - s.kappa_g));
  init_theta();
}

void AfHinf::init_theta() noexcept {
  for (int j = 0; j < 4; ++j) {
    for (int k = 0; k < rules_; ++k) {
      theta_f_[static_cast<std::size_t>(j * rules_ + k)] =
          s_.theta_f_init[static_cast<std::size_t>(j)];
      theta_g_[static_cast<std::size_t>(j * rules_ + k)] =
          s_.theta_g_init[static_cast<std::size_t>(j)];
    }
  }
  update_norms();
}

namespace {
// Squared norms of the four columns of a rules x 4 column-major Theta.
std::array<double, 4> column_squares(std::span<const double> theta, int rules) noexcept {
  std::array<double, 4> out{};
  for (std::size_t j = 0; j < 4; ++j)
    out[j] = Eigen::Map<const Eigen::VectorXd>(&theta[j * static_cast<std::size_t>(rules)], rules)
                 .squaredNorm();
  return out;
}
}  // namespace

void AfHinf::update_norms() noexcept {
  double sf = 0.0, sg = 0.0;
  for (std::size_t i = 0; i < theta_f_.size(); ++i) {
    sf += theta_f_[i] * theta_f_[i];
    sg += theta_g_[i] * theta_g_[i];
  }
  norm_f_ = std::sqrt(sf);
  norm_g_ = std::sqrt(sg);
  col_sq_f_ = column_squares(theta_f_, rules_);
  col_sq_g_ = column_squares(theta_g_, rules_);
}

void AfHinf::reset() noexcept {
  act_.reset();
  prev_feedback_nm_ = 0.0;
  init_theta();
}

bool AfHinf::theta_in_bound() const noexcept {
  if (!std::isfinite(norm_f_) || !std::isfinite(norm_g_)) return false;
  // The bound is the configured ball (checked also when no bound is enforced).
  constexpr double kTol = 1.0 + 1e-9;
  return norm_f_ <= s_.theta_f_max * kTol && norm_g_ <= s_.theta_g_max * kTol;
}

namespace {
bool copy_checked(std::span<const double> v, detail::AlignedDoubles& dst) noexcept {
  if (v.size() != dst.size()) return false;
  for (double d : v) {
    if (!std::isfinite(d)) return false;
  }
  std::copy(v.begin(), v.end(), dst.begin());
  return true;
}
}  // namespace

bool AfHinf::set_theta_f(std::span<const double> v) noexcept {
  const bool ok = copy_checked(v, theta_f_);
  update_norms();
  return ok;
}
bool AfHinf::set_theta_g(std::span<const double> v) noexcept {
  const bool ok = copy_checked(v, theta_g_);
  update_norms();
  return ok;
}

namespace {
double switch_fn(double s, double layer) noexcept {
  if (layer > 0.0) return std::clamp(s / layer, -1.0, 1.0);
  return s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0);
}
}  // namespace

double AfHinf::paper_command(const StateVec& e, const Reference& r, const Vec4& f_hat,
                             const Vec4& g_star) noexcept {
  sliding_ = btp_ * e;  // B^T P e
  const Vec4 v0 = -f_hat + r.xdd_r - k_ * e;
  const double inv1k = 1.0 / (1.0 - s_.kappa_g);
  Vec4 v = v0 + uh_gain_ * sliding_;
  for (int j = 0; j < 4; ++j) {
    const double m_e = s_.kappa_f + s_.kappa_g * std::abs(v0(j));  // bound of (37)'s M_e
    v(j) -= m_e * inv1k * switch_fn(sliding_(j), s_.boundary_layer);
  }
  return g_star.dot(v);
}

// The sampled design: -K z - K_prev u_prev replaces -K e + u_h in the actuated channel; the
// under-actuated channels get no linear demand (docs/control.md, "Design for the period").
double AfHinf::sampled_command(const StateVec& e, const Reference& r, const Vec4& f_hat,
                               const Vec4& g_star) noexcept {
  const Eigen::Vector4d z(e(state::kTheta), e(state::kAlpha), e(state::kThetaDot),
                          e(state::kAlphaDot));
  const double g4 = g4_nominal_;
  const double u_fb = -sampled_.k_state.dot(z) - sampled_.k_prev * prev_feedback_nm_;
  sliding_ = Vec4::Zero();
  sliding_(state::kAlpha) = sampled_.s_row.dot(z);
  Vec4 v0 = -f_hat + r.xdd_r;
  v0(state::kAlpha) += g4 * (u_fb + s_.rig.model.I1_kgm2 * r.xdd_r(state::kAlpha));
  const double inv1k = 1.0 / (1.0 - s_.kappa_g);
  const double m_e = s_.kappa_f + s_.kappa_g * std::abs(v0(state::kAlpha));
  Vec4 v = v0;
  v(state::kAlpha) -= m_e * inv1k * switch_fn(sliding_(state::kAlpha), sampled_.boundary_layer);
  return g_star.dot(v);
}

ControlOutput AfHinf::fault_output(ControlOutput out, double t_s) noexcept {
  out.fault = Fault::non_finite_internal;
  out.torque_nm = 0.0;
  out.torque_raw_nm = 0.0;
  out.saturated = false;
  act_.zero(t_s);
  prev_feedback_nm_ = 0.0;
  init_theta();  // estimates are unusable; start learning again from the initial values
  return out;
}

ControlOutput AfHinf::step(const ControlInput& in) noexcept {
  ControlOutput out;
  if (!input_ok(in, out)) {
    act_.zero(in.t_s);
    prev_feedback_nm_ = 0.0;
    return out;
  }
  const double dt = act_.dt(in.t_s);
  const Reference r = ref_.at(in.t_s);
  out.x_r = r.x_r;
  const StateVec e = in.x - r.x_r;
  out.e = e;

  const bool reference = s_.kernel == Kernel::reference;
  Vec4 f_hat, g_hat;
  if (reference) {
    basis_.evaluate_reference(in.x, xi_);
    rule_outputs_reference(f_hat, g_hat);
  } else {
    basis_.evaluate(in.x, xi_);
    rule_outputs(f_hat, g_hat);
  }
  // Damped pseudo-inverse of the 4x1 G^: G^T / (G^T G + reg^2).
  const Vec4 g_star = g_hat / (g_hat.squaredNorm() + s_.g_reg * s_.g_reg);
  const bool sampled = s_.design == Design::sampled;
  const double u_raw =
      sampled ? sampled_command(e, r, f_hat, g_star) : paper_command(e, r, f_hat, g_star);
  if (!std::isfinite(u_raw)) return fault_output(out, in.t_s);
  out.torque_raw_nm = u_raw;
  const double u = act_.apply(u_raw, dt, in.t_s, out.saturated);
  out.torque_nm = u;
  // The delay state is what the drive was told, less the feed-forward part.
  prev_feedback_nm_ = u - feedforward_inertia_kgm2_ * r.xdd_r(state::kAlpha);

  // The sampled law is a discrete law: one update per sample, whatever the jitter (a late
  // cycle neither integrates a longer step nor breaks the design's sample period).
  if (reference)
    adapt_reference(sampled ? s_.period_s : dt, u);
  else
    adapt(sampled ? s_.period_s : dt, u);
  if (!std::isfinite(norm_f_) || !std::isfinite(norm_g_)) return fault_output(out, in.t_s);
  return out;
}

void AfHinf::rule_outputs(Vec4& f_hat, Vec4& g_hat) const noexcept {
  std::array<double, 4> f{}, g{};
  dot_columns(xi_, theta_f_.data(), theta_g_.data(), f, g);
  f_hat = Vec4(f[0], f[1], f[2], f[3]);
  g_hat = Vec4(g[0], g[1], g[2], g[3]);
}

void AfHinf::rule_outputs_reference(Vec4& f_hat, Vec4& g_hat) const noexcept {
  f_hat = Vec4::Zero();
  g_hat = Vec4::Zero();
  const std::size_t nr = static_cast<std::size_t>(rules_);
  for (std::size_t j = 0; j < 4; ++j) {
    const double* tf = &theta_f_[j * nr];
    const double* tg = &theta_g_[j * nr];
    double af = 0.0, ag = 0.0;
    for (std::size_t k = 0; k < nr; ++k) {
      af += xi_[k] * tf[k];
      ag += xi_[k] * tg[k];
    }
    f_hat(static_cast<Eigen::Index>(j)) = af;
    g_hat(static_cast<Eigen::Index>(j)) = ag;
  }
}

// Scales Theta back onto the ball of radius norm_max when outside it.
void AfHinf::project(double norm_max, detail::AlignedDoubles& theta, double& norm,
                     std::array<double, 4>& col_sq) noexcept {
  if (!(norm > norm_max)) return;
  const double c = norm_max / norm;
  for (double& d : theta) d *= c;
  norm = norm_max;
  col_sq = column_squares(theta, rules_);
}

// Adaptive laws (39)-(40), explicit Euler, with the applied torque; bound by projection or
// sigma-modification. Column j changes by keep * theta_j + c_j xi; with keep = 1 and c_j = 0
// (the sampled design has a sliding variable only in the alpha channel) that is theta_j exactly,
// so the column and its squared norm are left as they are.
void AfHinf::adapt(double dt, double u) noexcept {
  const double sig_f = s_.theta_bound == ThetaBound::sigma ? s_.sigma_mod * s_.gamma_f : 0.0;
  const double sig_g = s_.theta_bound == ThetaBound::sigma ? s_.sigma_mod * s_.gamma_g : 0.0;
  const double keep_f = 1.0 - dt * sig_f;
  const double keep_g = 1.0 - dt * sig_g;
  const auto update = [&](detail::AlignedDoubles& theta, std::size_t j, double keep, double c,
                          std::array<double, 4>& col_sq) {
    if (keep == 1.0 && c == 0.0) return;
    const std::size_t nr = static_cast<std::size_t>(rules_);
    col_sq[j] = update_column(std::span<double>(&theta[j * nr], nr), xi_, keep, c);
  };
  for (std::size_t j = 0; j < 4; ++j) {
    const double sj = sliding_(static_cast<Eigen::Index>(j));
    update(theta_f_, j, keep_f, dt * s_.gamma_f * sj, col_sq_f_);
    update(theta_g_, j, keep_g, dt * s_.gamma_g * sj * u, col_sq_g_);
  }
  norm_f_ = std::sqrt(col_sq_f_[0] + col_sq_f_[1] + col_sq_f_[2] + col_sq_f_[3]);
  norm_g_ = std::sqrt(col_sq_g_[0] + col_sq_g_[1] + col_sq_g_[2] + col_sq_g_[3]);
  if (s_.theta_bound == ThetaBound::projection) {
    project(s_.theta_f_max, theta_f_, norm_f_, col_sq_f_);
    project(s_.theta_g_max, theta_g_, norm_g_, col_sq_g_);
  }
}

// The implementation before issue 13 (Kernel::reference): every column every step, the norms
// accumulated in the same pass.
void AfHinf::adapt_reference(double dt, double u) noexcept {
  const std::size_t nr = static_cast<std::size_t>(rules_);
  const double sig_f = s_.theta_bound == ThetaBound::sigma ? s_.sigma_mod * s_.gamma_f : 0.0;
  const double sig_g = s_.theta_bound == ThetaBound::sigma ? s_.sigma_mod * s_.gamma_g : 0.0;
  // One pass: update and accumulate the norms (the projection needs them every step).
  const double keep_f = 1.0 - dt * sig_f;
  const double keep_g = 1.0 - dt * sig_g;
  double sum_f = 0.0, sum_g = 0.0;
  for (std::size_t j = 0; j < 4; ++j) {
    const double cf = dt * s_.gamma_f * sliding_(static_cast<Eigen::Index>(j));
    const double cg = dt * s_.gamma_g * sliding_(static_cast<Eigen::Index>(j)) * u;
    double* tf = &theta_f_[j * nr];
    double* tg = &theta_g_[j * nr];
    for (std::size_t k = 0; k < nr; ++k) {
      tf[k] = keep_f * tf[k] + cf * xi_[k];
      tg[k] = keep_g * tg[k] + cg * xi_[k];
      sum_f += tf[k] * tf[k];
      sum_g += tg[k] * tg[k];
    }
  }
  norm_f_ = std::sqrt(sum_f);
  norm_g_ = std::sqrt(sum_g);
  if (s_.theta_bound == ThetaBound::projection) {
    if (norm_f_ > s_.theta_f_max) {
      const double c = s_.theta_f_max / norm_f_;
      for (double& d : theta_f_) d *= c;
      norm_f_ = s_.theta_f_max;
    }
    if (norm_g_ > s_.theta_g_max) {
      const double c = s_.theta_g_max / norm_g_;
      for (double& d : theta_g_) d *= c;
      norm_g_ = s_.theta_g_max;
    }
  }
}

}  // namespace rigdrive::control::detail
