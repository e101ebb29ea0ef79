#include "rigdrive/estimator/estimator.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <unsupported/Eigen/MatrixFunctions>

#include "rigdrive/control/sampled.hpp"

namespace rigdrive::estimator {

double wrap_pi(double a) noexcept {
  constexpr double two_pi = 2.0 * std::numbers::pi;
  a = std::fmod(a + std::numbers::pi, two_pi);
  if (a <= 0.0) a += two_pi;
  return a - std::numbers::pi;
}

std::optional<AxisObserver> make_axis_observer(const EstimatorSettings& s) {
  const double t = s.period_s;
  if (!(t > 0.0) || !(s.model.mass_kg > 0.0) || !(s.accel_noise_density > 0.0) ||
      !(s.position_noise_m > 0.0)) {
    return std::nullopt;
  }
  const double w2 = s.model.k_r_n_per_m / s.model.mass_kg;
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();  // [A b; 0 0] for the ZOH
  m(0, 1) = 1.0;
  m(1, 0) = -w2;
  m(1, 2) = 1.0;
  const Eigen::Matrix3d e = (m * t).exp();
  AxisObserver o;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) o.phi[i][j] = e(i, j);
    o.gam[i] = e(i, 2);
  }
  // Prior covariance from the filter Riccati equation (the dual of the control one).
  const Eigen::Matrix2d phi = e.topLeftCorner<2, 2>();
  const Eigen::Vector2d g = e.topRightCorner<2, 1>();
  // White unmodelled acceleration of density q_c (continuous): the same filter bandwidth at any
  // period, Q_d = q_c [T^3/3 T^2/2; T^2/2 T].
  const double qc = s.accel_noise_density * s.accel_noise_density;
  Eigen::Matrix2d q;
  q << qc * t * t * t / 3.0, qc * t * t / 2.0, qc * t * t / 2.0, qc * t;
  (void)g;
  const Eigen::MatrixXd h = (Eigen::MatrixXd(2, 1) << 1.0, 0.0).finished();
  const Eigen::MatrixXd r =
      Eigen::MatrixXd::Constant(1, 1, s.position_noise_m * s.position_noise_m);
  const auto p =
      control::solve_dare(phi.transpose(), h, q + 1e-30 * Eigen::Matrix2d::Identity(), r);
  if (!p) return std::nullopt;
  const double innov = (*p)(0, 0) + r(0, 0);
  o.gain[0] = (*p)(0, 0) / innov;
  o.gain[1] = (*p)(1, 0) / innov;
  return o;
}

Estimator::Estimator(double velocity_cutoff_hz) : cutoff_hz_(velocity_cutoff_hz) {
  settings_.method = VelocityMethod::derivative;
  settings_.velocity_cutoff_hz = velocity_cutoff_hz;
}

Estimator::Estimator(const EstimatorSettings& s)
    : settings_(s),
      obs_(s.method == VelocityMethod::observer ? make_axis_observer(s) : std::nullopt),
      cutoff_hz_(s.velocity_cutoff_hz) {
  if (!obs_) settings_.method = VelocityMethod::derivative;
}

void Estimator::reset() noexcept {
  // Keeps the settings and the observer gain (no allocation: reset runs on the RT thread).
  const EstimatorSettings s = settings_;
  const std::optional<AxisObserver> o = obs_;
  const double hz = cutoff_hz_;
  *this = Estimator(hz);
  settings_ = s;
  obs_ = o;
}

void Estimator::differentiate(double rho, double phi, int64_t t_ns) noexcept {
  if (have_disp_) {
    const double dt = static_cast<double>(t_ns - disp_t_ns_) * 1e-9;
    if (dt > 0.0) {
      const double a = 1.0 - std::exp(-2.0 * std::numbers::pi * cutoff_hz_ * dt);
      x_[4] += a * ((rho - rho_prev_) / dt - x_[4]);
      // φ differences wrapped too (φ may cross ±π when the rotor whirls backwards).
      x_[6] += a * (wrap_pi(phi - phi_prev_) / dt - x_[6]);
    }
  }
}

// Predicts over the time since the last call (whole periods) and corrects with xy if present.
void Estimator::observe(const std::array<double, 2>* xy, int64_t t_ns) noexcept {
  const AxisObserver& o = *obs_;
  if (!have_obs_) {
    if (xy == nullptr) return;
    pv_ = {(*xy)[0], (*xy)[1], 0.0, 0.0};
    have_obs_ = true;
    obs_t_ns_ = t_ns;
    return;
  }
  const double steps_f =
      std::round(static_cast<double>(t_ns - obs_t_ns_) * 1e-9 / settings_.period_s);
  const int steps = static_cast<int>(std::clamp(steps_f, 0.0, 1000.0));
  obs_t_ns_ = t_ns;
  const LateralModel& m = settings_.model;
  for (int k = 0; k < steps; ++k) {
    // Known accelerations of the lateral model at the current estimate.
    const double px = pv_[0], py = pv_[1];
    const double rho = std::hypot(px, py);
    double ax = 0.0, ay = 0.0;
    if (rho > 1e-9) {
      const double ux = px / rho, uy = py / rho;
      const double phi = x_[2];
      const double radial =
          (m.k_r_n_per_m * m.rho0_m - m.k_t_n_per_m * rho * phi * phi) / m.mass_kg;
      const double tangential = -m.k_t_n_per_m * rho * phi / m.mass_kg;
      ax = radial * ux - tangential * uy;
      ay = radial * uy + tangential * ux;
    }
    const double w2 = x_[7] * x_[7] * m.unbalance_kg_m / m.mass_kg;
    ax += w2 * std::cos(x_[3]);
    ay += w2 * std::sin(x_[3]);
    for (int axis = 0; axis < 2; ++axis) {
      const double p = pv_[static_cast<std::size_t>(axis)];
      const double v = pv_[static_cast<std::size_t>(axis + 2)];
      const double a = axis == 0 ? ax : ay;
      pv_[static_cast<std::size_t>(axis)] = o.phi[0][0] * p + o.phi[0][1] * v + o.gam[0] * a;
      pv_[static_cast<std::size_t>(axis + 2)] = o.phi[1][0] * p + o.phi[1][1] * v + o.gam[1] * a;
    }
  }
  if (xy == nullptr) return;
  for (int axis = 0; axis < 2; ++axis) {
    const double innov =
        (*xy)[static_cast<std::size_t>(axis)] - pv_[static_cast<std::size_t>(axis)];
    pv_[static_cast<std::size_t>(axis)] += o.gain[0] * innov;
    pv_[static_cast<std::size_t>(axis + 2)] += o.gain[1] * innov;
  }
}

std::array<double, 8> Estimator::update(const SensorSample& s, int64_t t_ns) noexcept {
  // Angles first: φ needs this cycle's θ.
  if (s.encoder_pos_vel && settings_.stator_encoder) {
    const double raw = (*s.encoder_pos_vel)[0];
    // Continuous θ: the first sample sets it, later ones add the wrapped increment, so a
    // single-turn encoder (or counter wrap) still gives a multi-turn angle.
    theta_meas_ = have_enc_ ? theta_meas_ + wrap_pi(raw - last_theta_raw_) : raw;
    last_theta_raw_ = raw;
    x_[1] = theta_meas_;
    x_[5] = (*s.encoder_pos_vel)[1];
    have_enc_ = true;
    enc_age_ = 0;
    enc_t_ns_ = t_ns;
  } else if (settings_.stator_encoder) {
    ++counters_.encoder_missing;
    ++enc_age_;
    if (have_enc_) x_[1] = theta_meas_ + x_[5] * static_cast<double>(t_ns - enc_t_ns_) * 1e-9;
  }
  if (s.drive_pos_vel) {
    const double raw = (*s.drive_pos_vel)[0];
    alpha_meas_ = have_drive_ ? alpha_meas_ + wrap_pi(raw - last_alpha_raw_) : raw;
    last_alpha_raw_ = raw;
    x_[3] = alpha_meas_;
    x_[7] = (*s.drive_pos_vel)[1];
    have_drive_ = true;
    drive_age_ = 0;
    drive_t_ns_ = t_ns;
  } else {
    ++counters_.drive_missing;
    ++drive_age_;
    if (have_drive_) x_[3] = alpha_meas_ + x_[7] * static_cast<double>(t_ns - drive_t_ns_) * 1e-9;
  }
  if (!settings_.stator_encoder) {  // no stator encoder: the rigid-string stand-in (header)
    x_[1] = x_[3];
    x_[5] = x_[7];
  }
  if (s.displacement_xy_m) {
    const double px = (*s.displacement_xy_m)[0];
    const double py = (*s.displacement_xy_m)[1];
    const double rho = std::hypot(px, py);
    const double phi = wrap_pi(std::atan2(py, px) - x_[1]);
    if (obs_) {
      const std::array<double, 2> xy{px, py};
      x_[2] = phi;  // the observer's bending term uses this sample's φ
      observe(&xy, t_ns);
      const double r2 = pv_[0] * pv_[0] + pv_[1] * pv_[1];
      if (r2 > 0.0) {
        x_[4] = (pv_[0] * pv_[2] + pv_[1] * pv_[3]) / std::sqrt(r2);
        x_[6] = (pv_[0] * pv_[3] - pv_[1] * pv_[2]) / r2 - x_[5];
      }
    } else {
      differentiate(rho, phi, t_ns);
    }
    rho_prev_ = rho;
    phi_prev_ = phi;
    disp_t_ns_ = t_ns;
    x_[0] = rho;
    x_[2] = phi;
    have_disp_ = true;
    disp_age_ = 0;
  } else if (settings_.lateral) {
    ++counters_.displacement_missing;
    ++disp_age_;
    if (obs_ && have_obs_) {
      observe(nullptr, t_ns);  // predict only
      const double r2 = pv_[0] * pv_[0] + pv_[1] * pv_[1];
      if (r2 > 0.0) {
        x_[0] = std::sqrt(r2);
        x_[2] = wrap_pi(std::atan2(pv_[1], pv_[0]) - x_[1]);
        x_[4] = (pv_[0] * pv_[2] + pv_[1] * pv_[3]) / x_[0];
        x_[6] = (pv_[0] * pv_[3] - pv_[1] * pv_[2]) / r2 - x_[5];
      }
    }
  }
  return x_;
}

}  // namespace rigdrive::estimator
