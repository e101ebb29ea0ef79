#include "offline_control.hpp"

#include <algorithm>
#include <utility>

namespace rigdrive::plant::app {

std::optional<std::string> OfflineControl::select(std::string_view name) {
  const auto names = control::controller_names();
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : "|") + n;
    return "--controller: unknown controller '" + std::string(name) + "' (expected " + list + ")";
  }
  name_ = name;
  return std::nullopt;
}

std::optional<std::string> OfflineControl::set(std::string_view assignment) {
  if (auto err = control::apply_setting(settings_, assignment)) return "--controller-set: " + *err;
  settings_touched_ = true;
  return std::nullopt;
}

std::optional<std::string> OfflineControl::build(const rig::Rig& believed,
                                                 double open_loop_torque_nm, double dt_control_s) {
  if (!active()) {
    if (settings_touched_) return std::string("--controller-set needs --controller");
    return std::nullopt;
  }
  settings_.rig = believed;
  settings_.open_loop_torque_nm = open_loop_torque_nm;
  settings_.period_s = dt_control_s;
  std::string err;
  auto ctl = control::make_controller(name_, settings_, &err);
  if (!ctl) return "--controller " + name_ + ": " + err;
  loop_ = std::make_unique<closed_loop::ClosedLoop>(std::move(ctl), settings_.rig.torque_limit_nm,
                                                    dt_control_s);
  loop_->set_skips(skip_p_, skip_seed_);
  return std::nullopt;
}

std::optional<std::string> OfflineControl::set_skip_probability(double p) {
  if (!(p >= 0.0 && p < 1.0)) return std::string("--skip-probability: must be in [0, 1)");
  skip_p_ = p;
  return std::nullopt;
}

TorqueSource OfflineControl::torque_source() {
  return loop_->torque_source();
}

std::vector<Metric> OfflineControl::metrics() {
  if (!loop_) return {};
  return loop_->metrics();
}

}  // namespace rigdrive::plant::app
