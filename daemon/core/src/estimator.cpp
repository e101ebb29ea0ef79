#include "rigdrive/daemon/estimator.hpp"

#include <cmath>
#include <numbers>

namespace rigdrive::daemon {

double wrap_pi(double a) noexcept {
  constexpr double two_pi = 2.0 * std::numbers::pi;
  a = std::fmod(a + std::numbers::pi, two_pi);
  if (a <= 0.0) a += two_pi;
  return a - std::numbers::pi;
}

void Estimator::reset() noexcept {
  *this = Estimator(cutoff_hz_);
}

std::array<double, 8> Estimator::update(const SensorSample& s, int64_t t_ns) noexcept {
  // Angles first: φ needs this cycle's θ.
  if (s.encoder_pos_vel) {
    const double raw = (*s.encoder_pos_vel)[0];
    // Continuous θ: the first sample sets it, later ones add the wrapped increment, so a
    // single-turn encoder (or counter wrap) still gives a multi-turn angle.
    x_[1] = have_enc_ ? x_[1] + wrap_pi(raw - last_theta_raw_) : raw;
    last_theta_raw_ = raw;
    x_[5] = (*s.encoder_pos_vel)[1];
    have_enc_ = true;
    enc_age_ = 0;
  } else {
    ++counters_.encoder_missing;
    ++enc_age_;
  }
  if (s.drive_pos_vel) {
    const double raw = (*s.drive_pos_vel)[0];
    x_[3] = have_drive_ ? x_[3] + wrap_pi(raw - last_alpha_raw_) : raw;
    last_alpha_raw_ = raw;
    x_[7] = (*s.drive_pos_vel)[1];
    have_drive_ = true;
    drive_age_ = 0;
  } else {
    ++counters_.drive_missing;
    ++drive_age_;
  }
  if (s.displacement_xy_m) {
    const double px = (*s.displacement_xy_m)[0];
    const double py = (*s.displacement_xy_m)[1];
    const double rho = std::hypot(px, py);
    const double phi = wrap_pi(std::atan2(py, px) - x_[1]);
    if (have_disp_) {
      const double dt = static_cast<double>(t_ns - disp_t_ns_) * 1e-9;
      if (dt > 0.0) {
        const double a = 1.0 - std::exp(-2.0 * std::numbers::pi * cutoff_hz_ * dt);
        x_[4] += a * ((rho - rho_prev_) / dt - x_[4]);
        // φ differences wrapped too (φ may cross ±π when the rotor whirls backwards).
        x_[6] += a * (wrap_pi(phi - phi_prev_) / dt - x_[6]);
      }
    }
    rho_prev_ = rho;
    phi_prev_ = phi;
    disp_t_ns_ = t_ns;
    x_[0] = rho;
    x_[2] = phi;
    have_disp_ = true;
    disp_age_ = 0;
  } else {
    ++counters_.displacement_missing;
    ++disp_age_;
  }
  return x_;
}

}  // namespace rigdrive::daemon
