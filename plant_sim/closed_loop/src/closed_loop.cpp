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
  const double u = out.torque_nm;
  max_u_ = std::max(max_u_, std::abs(u));
  sum_u2_ += u * u;
  ++n_u_;
  if (out.fault != Fault::none) ++faults_;
  if (t_s >= kLimitFrom_s) {
    ++n_after_1s_;
    if (std::abs(u) >= limit_nm_ * (1.0 - 1e-9)) ++n_at_limit_;
  }
  if (has_prev_ && dt_s > 0.0) {
    const double du = (u - prev_u_) / dt_s;
    sum_du2_ += du * du;
    ++n_du_;
  }
  has_prev_ = true;
  prev_u_ = u;
  if (t_s >= settle_s_) {
    const double eth = x(state::kThetaDot) - out.x_r(state::kThetaDot);
    const double eal = x(state::kAlphaDot) - out.x_r(state::kAlphaDot);
    sum_th_ += eth * eth;
    sum_al_ += eal * eal;
    ++n_late_;
  }
}

void ClosedLoopMetrics::finish(const Controller& c) {
  norm_f_ = c.theta_f_norm();
  norm_g_ = c.theta_g_norm();
}

std::vector<plant::Metric> ClosedLoopMetrics::summary() const {
  auto rms = [](double sum, long n) {
    return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
  };
  return {
      {"rms_speed_err_theta", rms(sum_th_, n_late_)},
      {"rms_speed_err_alpha", rms(sum_al_, n_late_)},
      {"max_abs_u", max_u_},
      {"rms_u", rms(sum_u2_, n_u_)},
      {"rms_du_dt", rms(sum_du2_, n_du_)},
      {"torque_limit_fraction",
       n_after_1s_ > 0 ? static_cast<double>(n_at_limit_) / static_cast<double>(n_after_1s_) : 0.0},
      {"theta_f_norm", norm_f_},
      {"theta_g_norm", norm_g_},
      {"fault_periods", static_cast<double>(faults_)}};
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
