// The --controller / --controller-set options of rigdrive-sim offline: the controller they name,
// built for the control period and closing the loop (rigdrive::closed_loop).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "rigdrive/closed_loop/closed_loop.hpp"
#include "rigdrive/control/controller.hpp"

namespace rigdrive::plant::app {

class OfflineControl {
 public:
  // Selects the controller by name (none|pid|afhinf|afhinf-literal|...). Error names the choices.
  [[nodiscard]] std::optional<std::string> select(std::string_view name);
  // Applies NAME=VALUE to the controller settings.
  [[nodiscard]] std::optional<std::string> set(std::string_view assignment);
  [[nodiscard]] bool active() const { return !name_.empty(); }
  [[nodiscard]] const std::string& name() const { return name_; }
  // Builds the controller once all options are parsed. The open-loop controller "none" uses
  // open_loop_torque_nm (from --torque); period_s is set to the control period.
  // The controller designs from `believed` (the rig file, or --controller-rig).
  [[nodiscard]] std::optional<std::string> build(const rig::Rig& believed,
                                                 double open_loop_torque_nm, double dt_control_s);
  // Periods skipped with probability p (0 <= p < 1) from the sequence of `seed`
  // (ClosedLoop::set_skips).
  [[nodiscard]] std::optional<std::string> set_skip_probability(double p);
  void set_skip_seed(uint64_t seed) { skip_seed_ = seed; }
  [[nodiscard]] long skipped_periods() const { return loop_ ? loop_->skipped_periods() : 0; }
  [[nodiscard]] double skip_probability() const { return skip_p_; }
  // Torque source for run_offline() (after a successful build()); refers to *this.
  [[nodiscard]] TorqueSource torque_source();
  // The controller metrics (call after the run); none without a controller.
  [[nodiscard]] std::vector<Metric> metrics();
  [[nodiscard]] const control::ControllerSettings& settings() const { return settings_; }

 private:
  std::string name_;
  control::ControllerSettings settings_;
  bool settings_touched_ = false;
  double skip_p_ = 0.0;
  uint64_t skip_seed_ = 1;
  std::unique_ptr<closed_loop::ClosedLoop> loop_;
};

}  // namespace rigdrive::plant::app
