#include "persist.hpp"

#include <filesystem>
#include <system_error>

namespace rigdrive::daemon {

// Θ restore: the saved values if they fit this controller, else its initial values (said in
// the log and in status persistence.restore).
Persist restore_theta(const Config& cfg, control::Controller& controller) {
  Persist persist;
  persist.dir = cfg.persistence.state_dir;
  persist.controller = cfg.controller.name;
  persist.shape = controller.theta_shape();
  {
    std::error_code ec;
    std::filesystem::create_directories(persist.dir, ec);
    if (ec) spdlog::error("state directory {}: {}", persist.dir, ec.message());
  }
  if (persist.shape.size() == 0) return persist;
  const LoadResult lr =
      load_theta(persist.dir, cfg.controller.name, persist.shape.rules, persist.shape.outputs);
  const char* const kStatus[] = {"loaded", "missing", "incompatible", "corrupt"};
  persist.restore = {{"status", kStatus[static_cast<int>(lr.status)]},
                     {"message", lr.message},
                     {"set_aside", lr.set_aside}};
  if (lr.status == LoadStatus::loaded) {
    const bool ok =
        controller.set_theta_f(lr.record.theta_f) && controller.set_theta_g(lr.record.theta_g);
    if (ok) {
      persist.restore["theta_f_norm"] = controller.theta_f_norm();
      persist.restore["theta_g_norm"] = controller.theta_g_norm();
      spdlog::info("restored Θ from {}/{}: ‖Θ_f‖={:.6g} ‖Θ_g‖={:.6g}", persist.dir, kThetaFileName,
                   controller.theta_f_norm(), controller.theta_g_norm());
    } else {
      controller.reset();
      persist.restore["status"] = "incompatible";
      persist.restore["message"] = "the controller refused the saved values";
      spdlog::warn("saved Θ refused by the controller; starting from the initial values");
    }
  } else if (lr.status == LoadStatus::missing) {
    spdlog::info("no saved Θ in {}: starting from the initial values", persist.dir);
  } else {
    spdlog::warn("saved Θ not used: {}{}; starting from the initial values", lr.message,
                 lr.set_aside.empty() ? "" : " (moved to " + lr.set_aside + ")");
  }
  return persist;
}

}  // namespace rigdrive::daemon
