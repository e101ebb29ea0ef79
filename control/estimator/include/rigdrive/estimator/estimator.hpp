// State estimator: the controller's x = [ρ θ φ α ρ̇ θ̇ φ̇ α̇] from what the rig's sensors send.
//
// - ρ, and the angle ψ of the rotor centre, from the two orthogonal probes: ρ = hypot(x, y),
//   ψ = atan2(y, x). The rotor centre turns with the stator plus the bending rotation, so
//   φ = wrap(ψ − θ) (wrapped to (−π, π]).
// - θ from the stator encoder, α from the drive's position actual; both made continuous
//   (multi-turn) by accumulating wrapped increments, so they grow with the rotation. A rig
//   without a stator encoder (stator_encoder = false) has θ, θ̇ unmeasured: they stand in as
//   α, α̇ (a rigid string, no twist), which only the laws that do not use θ may run on (the
//   daemon's config check refuses the others; a bit-speed observer is not here yet).
// - θ̇ from the encoder's velocity, α̇ from the drive's velocity actual (no differentiation).
// - ρ̇, φ̇ (estimator.velocity_method):
//   * observer (default): a Kalman filter of the rotor centre in Cartesian coordinates (no
//     polar singularity, no angle wrap), per axis p'' = −ω_r² p + a_known + w with ω_r² = K_r/M_t
//     and the known accelerations of the lateral model (ρ0 offset, K_t bending, unbalance
//     c α̇²) evaluated at the last sample; steady-state gain from the discrete Riccati equation
//     at the loop period (accel_noise_density, position_noise_m). Then ρ̇ = p·v/|p|,
//     ψ̇ = (p × v)/|p|², φ̇ = ψ̇ − θ̇. A missing sample predicts without correcting.
//   * derivative: backward difference over the time since the previous fresh sample, through a
//     first-order low-pass ("dirty derivative"): v ← v + a (d − v), a = 1 − exp(−2π f_c Δt),
//     f_c = velocity_cutoff_hz. Δt is the true time between fresh samples, so a missing sample
//     neither fakes a zero velocity nor doubles the next difference.
// - A missing sample (no PDO this cycle) is counted per source and predicted from the last one:
//   θ and α move on at their last measured rate (a sampled law takes a held angle for a one-
//   period delay), θ̇ and α̇ keep their values, and with the observer ρ, φ, ρ̇, φ̇ come from its
//   prediction (with the derivative method they keep the last sample).
// Pure and allocation-free.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <utility>

namespace rigdrive::estimator {

struct SensorSample {
  // Each group is present when its PDO arrived this cycle.
  std::optional<std::array<double, 2>> displacement_xy_m;
  std::optional<std::array<double, 2>> encoder_pos_vel;  // θ [rad], θ̇ [rad/s]
  std::optional<std::array<double, 2>> drive_pos_vel;    // α [rad], α̇ [rad/s]
};

struct EstimatorCounters {
  uint64_t displacement_missing = 0;
  uint64_t encoder_missing = 0;
  uint64_t drive_missing = 0;
};

double wrap_pi(double angle) noexcept;  // to (−π, π]

enum class VelocityMethod : uint8_t { observer, derivative };

// Nominal lateral model of the observer (Table I).
struct LateralModel {
  double mass_kg = 0.715;          // M_t = m + m_b
  double k_r_n_per_m = 27.2;       // radial stiffness
  double k_t_n_per_m = 27.2;       // tangential bending stiffness (V = K_t (ρ φ)² / 2)
  double rho0_m = 1e-3;            // unstressed radial position
  double unbalance_kg_m = 1.4e-4;  // c = m_b e
};

struct EstimatorSettings {
  VelocityMethod method = VelocityMethod::observer;
  double period_s = 1e-3;            // the loop period the observer gain is computed for
  double velocity_cutoff_hz = 30.0;  // derivative method
  double accel_noise_density = 0.1;  // observer: unmodelled acceleration [m/s^2 per sqrt(Hz)]
  double position_noise_m = 1e-6;    // observer: std of a probe reading
  // false: a rig without lateral motion and without probes; rho, phi and their rates stay 0 and
  // valid() needs no displacement sample.
  bool lateral = true;
  // false: a rig without a stator encoder; theta, theta-dot are alpha, alpha-dot and valid()
  // needs no encoder sample.
  bool stator_encoder = true;
  LateralModel model;
};

// Steady-state Kalman filter of one Cartesian axis (shared gain for x and y).
struct AxisObserver {
  double phi[2][2]{};  // e^{A T}
  double gam[2]{};     // ZOH of a known acceleration
  double gain[2]{};    // Kalman gain on the position innovation
};
// nullopt if the Riccati equation has no solution for these settings. May allocate.
[[nodiscard]] std::optional<AxisObserver> make_axis_observer(const EstimatorSettings& s);

class Estimator {
 public:
  // The derivative method with this cut-off (period-independent).
  explicit Estimator(double velocity_cutoff_hz);
  // Builds the observer gain (allocates); falls back to the derivative method if it cannot.
  explicit Estimator(const EstimatorSettings& s);

  // One cycle at time t_ns. Returns the state; valid() says whether every source has been seen
  // at least once (before that the missing parts are 0).
  std::array<double, 8> update(const SensorSample& s, int64_t t_ns) noexcept;
  [[nodiscard]] bool valid() const noexcept {
    return (have_disp_ || !settings_.lateral) && (have_enc_ || !settings_.stator_encoder) &&
           have_drive_;
  }
  [[nodiscard]] const EstimatorCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] const std::array<double, 8>& state() const noexcept { return x_; }
  // Cycles since each source last delivered (0 = this cycle).
  [[nodiscard]] int64_t displacement_age() const noexcept { return disp_age_; }
  [[nodiscard]] int64_t encoder_age() const noexcept { return enc_age_; }
  [[nodiscard]] int64_t drive_age() const noexcept { return drive_age_; }
  void reset() noexcept;

 private:
  void observe(const std::array<double, 2>* xy, int64_t t_ns) noexcept;
  void differentiate(double rho, double phi, int64_t t_ns) noexcept;

  EstimatorSettings settings_;
  std::optional<AxisObserver> obs_;
  double cutoff_hz_;
  std::array<double, 4> pv_{};  // observer state: px, py, vx, vy
  bool have_obs_ = false;
  std::array<double, 8> x_{};
  EstimatorCounters counters_{};
  bool have_disp_ = false, have_enc_ = false, have_drive_ = false;
  double last_theta_raw_ = 0.0, last_alpha_raw_ = 0.0;
  double theta_meas_ = 0.0, alpha_meas_ = 0.0;  // continuous angles of the last fresh samples
  int64_t enc_t_ns_ = 0, drive_t_ns_ = 0;       // when they were taken
  double rho_prev_ = 0.0, phi_prev_ = 0.0;
  int64_t disp_t_ns_ = 0;
  int64_t obs_t_ns_ = 0;
  int64_t disp_age_ = 0, enc_age_ = 0, drive_age_ = 0;
};

}  // namespace rigdrive::estimator
