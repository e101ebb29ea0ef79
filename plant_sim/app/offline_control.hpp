// The --controller / --controller-set options of rigdrive-sim offline: the controller they name,
// built for the control period and closing the loop (rigdrive::closed_loop).
#pragma once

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
  // Builds the controller once all options are parsed. The open-loop controller "none" uses
  // open_loop_torque_nm (from --torque); period_s is set to the control period.
  [[nodiscard]] std::optional<std::string> build(double open_loop_torque_nm, double dt_control_s);
  // Torque source for run_offline() (after a successful build()); refers to *this.
  [[nodiscard]] TorqueSource torque_source();
  // The controller metrics (call after the run); none without a controller.
  [[nodiscard]] std::vector<Metric> metrics();
  [[nodiscard]] const control::ControllerSettings& settings() const { return settings_; }

 private:
  std::string name_;
  control::ControllerSettings settings_;
  bool settings_touched_ = false;
  std::unique_ptr<closed_loop::ClosedLoop> loop_;
};

}  // namespace rigdrive::plant::app
