// Concrete controllers (library-internal; use make_controller()).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "rigdrive/control/aligned_vector.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/design.hpp"
#include "rigdrive/control/fuzzy.hpp"
#include "rigdrive/control/sampled.hpp"

namespace rigdrive::control::detail {

// Torque saturation + slew-rate limit and the control-period bookkeeping shared by all laws.
class Actuator {
 public:
  explicit Actuator(const ControllerSettings& s) noexcept
      : limit_nm_(s.rig.torque_limit_nm), slew_nm_s_(s.rig.slew_limit_nm_per_s), period_s_(s.period_s) {}
  // Time since the previous step, clamped to [0, 10 periods]; the nominal period on the first.
  [[nodiscard]] double dt(double t_s) const noexcept;
  // Applies the limits and remembers the command; returns the limited torque.
  double apply(double u_raw_nm, double dt_s, double t_s, bool& saturated) noexcept;
  // Fault: command 0 now (the drive is told 0 at once; the slew limit restarts from 0).
  void zero(double t_s) noexcept;
  void reset() noexcept {
    has_last_ = false;
    last_u_nm_ = 0.0;
  }

 private:
  double limit_nm_, slew_nm_s_, period_s_;
  bool has_last_ = false;
  double last_t_s_ = 0.0;
  double last_u_nm_ = 0.0;
};

// Finite check of the input; on failure fills a fault output.
bool input_ok(const ControlInput& in, ControlOutput& out) noexcept;

class OpenLoop final : public Controller {
 public:
  explicit OpenLoop(const ControllerSettings& s)
      : torque_nm_(s.open_loop_torque_nm), ref_(s), act_(s) {}
  ControlOutput step(const ControlInput& in) noexcept override;
  void reset() noexcept override { act_.reset(); }
  [[nodiscard]] std::string_view name() const noexcept override { return "none"; }

 private:
  double torque_nm_;
  ReferenceGenerator ref_;
  Actuator act_;
};

class Pid final : public Controller {
 public:
  explicit Pid(const ControllerSettings& s, std::string name = "pid")
      : s_(s), name_(std::move(name)), ref_(s), act_(s) {}
  ControlOutput step(const ControlInput& in) noexcept override;
  void reset() noexcept override;
  [[nodiscard]] std::string_view name() const noexcept override { return name_; }

 private:
  ControllerSettings s_;
  std::string name_;
  ReferenceGenerator ref_;
  Actuator act_;
  double integral_nm_ = 0.0;
  double last_speed_ = 0.0;
  bool has_last_ = false;
};

class AfHinf final : public Controller {
 public:
  // sampled: the gains of design_sampled() (used when s.design == Design::sampled).
  AfHinf(const ControllerSettings& s, const Mat8& p, const SampledDesign& sampled,
         std::string name);
  ControlOutput step(const ControlInput& in) noexcept override;
  void reset() noexcept override;
  [[nodiscard]] std::string_view name() const noexcept override { return name_; }
  [[nodiscard]] ThetaShape theta_shape() const noexcept override { return {rules_, 4}; }
  [[nodiscard]] std::span<const double> theta_f() const noexcept override { return theta_f_; }
  [[nodiscard]] std::span<const double> theta_g() const noexcept override { return theta_g_; }
  bool set_theta_f(std::span<const double> v) noexcept override;
  bool set_theta_g(std::span<const double> v) noexcept override;
  [[nodiscard]] double theta_f_norm() const noexcept override { return norm_f_; }
  [[nodiscard]] double theta_g_norm() const noexcept override { return norm_g_; }
  [[nodiscard]] bool theta_in_bound() const noexcept override;

 private:
  void init_theta() noexcept;
  void update_norms() noexcept;
  // The law's command before the actuator; fills s_ (B^T P e or its sampled analogue).
  double paper_command(const StateVec& e, const Reference& r, const Vec4& f_hat,
                       const Vec4& g_star) noexcept;
  double sampled_command(const StateVec& e, const Reference& r, const Vec4& f_hat,
                         const Vec4& g_star) noexcept;
  // F^ = Xi Theta_f, G^ = Xi Theta_g from xi_ (fast: two 4-column products; reference: the
  // rules one by one).
  void rule_outputs(Vec4& f_hat, Vec4& g_hat) const noexcept;
  void rule_outputs_reference(Vec4& f_hat, Vec4& g_hat) const noexcept;
  // Adaptive laws (39)-(40) and the bound. fast: a column whose update is exactly zero (no
  // sliding variable in that channel, no sigma term) is left alone and keeps its cached squared
  // norm; reference: every column every step, norms in one pass.
  void adapt(double dt, double u) noexcept;
  void adapt_reference(double dt, double u) noexcept;
  void project(double norm_max, detail::AlignedDoubles& theta, double& norm,
               std::array<double, 4>& col_sq) noexcept;
  ControlOutput fault_output(ControlOutput out, double t_s) noexcept;

  ControllerSettings s_;
  std::string name_;
  FuzzyBasis basis_;
  ReferenceGenerator ref_;
  Actuator act_;
  int rules_;
  Mat4x8 k_;
  Mat4x8 btp_;      // B^T P
  double uh_gain_;  // signed R^-1 / (2 (1 - kappa_g))
  SampledDesign sampled_;
  double g4_nominal_;                // nominal input gain of alpha [rad/s^2 per N m]
  double feedforward_inertia_kgm2_;  // I1 + 1/g4: the whole drive follows x_r''
  double prev_feedback_nm_ = 0.0;    // delay state of the sampled design
  Vec4 sliding_ = Vec4::Zero();      // s = B^T P e (or its sampled analogue) of the last step
  detail::AlignedDoubles xi_;        // basis values (rules)
  detail::AlignedDoubles theta_f_;   // rules x 4, column-major
  detail::AlignedDoubles theta_g_;
  double norm_f_ = 0.0, norm_g_ = 0.0;
  std::array<double, 4> col_sq_f_{}, col_sq_g_{};  // squared norms of the Theta columns (fast)
};

// An inner speed law plus a damping torque, the sum limited again (so the applied torque respects
// both limits, and gain 0 reproduces the inner law exactly). Forwards everything but step() and
// the damping's own state to the inner law; Θ is the inner law's.
class DampedLaw : public Controller {
 public:
  DampedLaw(std::unique_ptr<Controller> inner, const ControllerSettings& s, std::string name)
      : inner_(std::move(inner)), s_(s), act_(s), name_(std::move(name)) {}

  void reset() noexcept final {
    inner_->reset();
    act_.reset();
    clear_state();
  }
  [[nodiscard]] std::string_view name() const noexcept final { return name_; }
  [[nodiscard]] ThetaShape theta_shape() const noexcept final { return inner_->theta_shape(); }
  [[nodiscard]] std::span<const double> theta_f() const noexcept final { return inner_->theta_f(); }
  [[nodiscard]] std::span<const double> theta_g() const noexcept final { return inner_->theta_g(); }
  bool set_theta_f(std::span<const double> v) noexcept final { return inner_->set_theta_f(v); }
  bool set_theta_g(std::span<const double> v) noexcept final { return inner_->set_theta_g(v); }
  [[nodiscard]] double theta_f_norm() const noexcept final { return inner_->theta_f_norm(); }
  [[nodiscard]] double theta_g_norm() const noexcept final { return inner_->theta_g_norm(); }
  [[nodiscard]] bool theta_in_bound() const noexcept final { return inner_->theta_in_bound(); }

 protected:
  // The damping's own filters and predictions, cleared on reset and on a fault.
  virtual void clear_state() noexcept {}

  std::unique_ptr<Controller> inner_;
  ControllerSettings s_;
  Actuator act_;

 private:
  std::string name_;
};

}  // namespace rigdrive::control::detail
