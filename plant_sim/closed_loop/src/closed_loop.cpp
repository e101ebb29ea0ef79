#include "rigdrive/closed_loop/closed_loop.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "rigdrive/common/state_index.hpp"

namespace rigdrive::closed_loop {

using control::Controller;
using control::ControlOutput;
using control::Fault;
using control::StateVec;

void ClosedLoopMetrics::sample(double t_s, const StateVec& x, const ControlOutput& out,
                               double dt_s) {
  stats_.add(t_s, dt_s, out.torque_nm, x(state::kThetaDot) - out.x_r(state::kThetaDot),
             x(state::kAlphaDot) - out.x_r(state::kAlphaDot), out.fault != Fault::none);
}

void ClosedLoopMetrics::finish(const Controller& c) {
  norm_f_ = c.theta_f_norm();
  norm_g_ = c.theta_g_norm();
}

std::vector<plant::Metric> ClosedLoopMetrics::summary() const {
  return {{"rms_speed_err_theta", stats_.rms_speed_err_theta()},
          {"rms_speed_err_alpha", stats_.rms_speed_err_alpha()},
          {"max_abs_u", stats_.max_abs_u_nm},
          {"rms_u", stats_.rms_u()},
          {"rms_du_dt", stats_.rms_du_dt()},
          {"torque_limit_fraction", stats_.torque_limit_fraction()},
          {"theta_f_norm", norm_f_},
          {"theta_g_norm", norm_g_},
          {"fault_periods", static_cast<double>(stats_.fault_periods)}};
}

ClosedLoop::ClosedLoop(std::unique_ptr<Controller> controller, double torque_limit_nm,
                       double dt_control_s, double settle_s)
    : ctl_(std::move(controller)), metrics_(settle_s, torque_limit_nm), dt_s_(dt_control_s) {}

void ClosedLoop::set_skips(double probability, uint64_t seed) {
  skip_p_ = probability;
  skip_seed_ = seed;
}

namespace {
// splitmix64: a fixed, portable sequence (std:: distributions differ between libraries).
uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}
}  // namespace

plant::TorqueSource ClosedLoop::torque_source() {
  skip_state_ = skip_seed_;
  steps_ = skipped_ = held_periods_ = 0;
  return [this](double t_s, const plant::State& x) {
    if (steps_++ > 0 && skip_p_ > 0.0) {
      const double u01 = static_cast<double>(splitmix64(skip_state_) >> 11) * 0x1.0p-53;
      if (u01 < skip_p_) {
        ++skipped_;
        ++held_periods_;
        return last_torque_nm_;  // the loop did not run: the drive holds the last torque
      }
    }
    const ControlOutput out = ctl_->step({t_s, x});
    metrics_.sample(t_s, x, out, dt_s_ * static_cast<double>(1 + held_periods_));
    held_periods_ = 0;
    last_torque_nm_ = out.torque_nm;
    return out.torque_nm;
  };
}

std::vector<plant::Metric> ClosedLoop::metrics() {
  metrics_.finish(*ctl_);
  return metrics_.summary();
}

}  // namespace rigdrive::closed_loop
