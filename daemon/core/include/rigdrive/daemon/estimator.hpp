// State estimator: the controller's x = [ρ θ φ α ρ̇ θ̇ φ̇ α̇] from what the rig's sensors send.
//
// - ρ, and the angle ψ of the rotor centre, from the two orthogonal probes: ρ = hypot(x, y),
//   ψ = atan2(y, x). The rotor centre turns with the stator plus the bending rotation, so
//   φ = wrap(ψ − θ) (wrapped to (−π, π]).
// - θ from the stator encoder, α from the drive's position actual; both made continuous
//   (multi-turn) by accumulating wrapped increments, so they grow with the rotation.
// - θ̇ from the encoder's velocity, α̇ from the drive's velocity actual (no differentiation).
// - ρ̇, φ̇: backward difference over the time since the previous fresh sample, through a
//   first-order low-pass ("dirty derivative"): v ← v + a (d − v), a = 1 − exp(−2π f_c Δt),
//   f_c = estimator.velocity_cutoff_hz. Δt is the true time between fresh samples, so a
//   missing sample neither fakes a zero velocity nor doubles the next difference.
// - A missing sample (no PDO this cycle) keeps the last value; it is counted per source.
// Pure and allocation-free.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

namespace rigdrive::daemon {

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

class Estimator {
 public:
  explicit Estimator(double velocity_cutoff_hz) : cutoff_hz_(velocity_cutoff_hz) {}

  // One cycle at time t_ns. Returns the state; valid() says whether every source has been seen
  // at least once (before that the missing parts are 0).
  std::array<double, 8> update(const SensorSample& s, int64_t t_ns) noexcept;
  [[nodiscard]] bool valid() const noexcept { return have_disp_ && have_enc_ && have_drive_; }
  [[nodiscard]] const EstimatorCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] const std::array<double, 8>& state() const noexcept { return x_; }
  // Cycles since each source last delivered (0 = this cycle).
  [[nodiscard]] int64_t displacement_age() const noexcept { return disp_age_; }
  [[nodiscard]] int64_t encoder_age() const noexcept { return enc_age_; }
  [[nodiscard]] int64_t drive_age() const noexcept { return drive_age_; }
  void reset() noexcept;

 private:
  double cutoff_hz_;
  std::array<double, 8> x_{};
  EstimatorCounters counters_{};
  bool have_disp_ = false, have_enc_ = false, have_drive_ = false;
  double last_theta_raw_ = 0.0, last_alpha_raw_ = 0.0;
  double rho_prev_ = 0.0, phi_prev_ = 0.0;
  int64_t disp_t_ns_ = 0;
  int64_t disp_age_ = 0, enc_age_ = 0, drive_age_ = 0;
};

}  // namespace rigdrive::daemon
