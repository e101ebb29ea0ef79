// Θ persistence of rigdrived: where it is kept, what the start restored, the saves and their
// failures (status "persistence"), on the non-RT thread.
#pragma once

#include <spdlog/spdlog.h>

#include <cstdint>
#include <ctime>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/config.hpp"
#include "rigdrive/daemon/persistence.hpp"
#include "rigdrive/daemon/rt_loop.hpp"

namespace rigdrive::daemon {

struct Persist {
  std::string dir;
  std::string controller;
  control::ThetaShape shape;
  nlohmann::json restore = nlohmann::json::object();
  int64_t last_save_unix_s = 0;
  std::string last_error;
  uint64_t saves = 0;
  uint64_t failures = 0;         // failed saves since start
  std::string logged_error;      // the periodic-save error last logged ("" = none outstanding)
  uint64_t failures_logged = 0;  // `failures` at the first failure of the current outage

  nlohmann::json to_json() const {
    return {{"state_dir", dir},        {"file", dir + "/" + kThetaFileName},
            {"restore", restore},      {"saves", saves},
            {"failures", failures},    {"last_save_unix_s", last_save_unix_s},
            {"last_error", last_error}};
  }

  // Saves what the loop hands over. Returns an error text or nullopt.
  std::optional<std::string> save(RtLoop& loop) {
    if (shape.size() == 0) return std::nullopt;  // nothing learned by this controller
    ThetaRecord rec{controller, shape.rules, shape.outputs, {}, {}};
    if (!loop.copy_theta(rec.theta_f, rec.theta_g, 2'000'000'000)) {
      last_error = "the RT loop did not hand over Θ in time";
      ++failures;
      return last_error;
    }
    if (auto err = save_theta(dir, rec)) {
      last_error = *err;
      ++failures;
      return err;
    }
    last_error.clear();
    ++saves;
    last_save_unix_s = static_cast<int64_t>(std::time(nullptr));
    return std::nullopt;
  }

  // A periodic save's outcome for the log: each distinct error once (a full or read-only disk
  // at a short save_interval_s must not flood the journal; status counts every failure), and
  // the recovery once.
  void log_periodic(const std::optional<std::string>& err) {
    if (err) {
      if (*err != logged_error) {
        spdlog::error("saving Θ: {} (repeats are counted in status persistence.failures)", *err);
        if (logged_error.empty()) failures_logged = failures;  // the outage's first failure
        logged_error = *err;
      }
    } else if (!logged_error.empty()) {
      spdlog::info("saving Θ works again after {} failed saves", failures - failures_logged + 1);
      logged_error.clear();
    }
  }
};

// Θ restore: the saved values if they fit this controller, else its initial values (said in
// the log and in status persistence.restore).
Persist restore_theta(const Config& cfg, control::Controller& controller);

}  // namespace rigdrive::daemon
