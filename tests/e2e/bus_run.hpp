// Helpers of the bus tests: rigdrived (over the embedded simulator bus or vcan) run from the same
// initial state and period as `rigdrive-sim offline`, and the comparison of their run metrics.
//
// The fair comparison (docs/daemon.md, "Bus vs offline"): the simulator holds the rig at x0 until
// the drive is enabled (hold_until_enabled), rigdrived takes its first control step on that SYNC's
// sample at controller time 0, the metrics cover metrics.window_s of control with the same
// settle time (2 s) as the offline run of --duration window_s.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon_fixture.hpp"

namespace rigdrive::test {

using nlohmann::json;

// The paper's initial state: rest at rho = 19 mm.
inline const std::vector<double> kPaperX0{0.019, 0, 0, 0, 0, 0, 0, 0};
constexpr double kWindowS = 5.0;  // control stretch compared (settle 2 s, as offline)
constexpr double kSettleS = 2.0;

struct ControllerChoice {
  std::string name;
  json settings = json::object();
};

// controller.name and .settings of the shipped config (the recommended controller).
inline ControllerChoice recommended_controller(const std::string& config_path) {
  std::ifstream in(config_path);
  const json j = json::parse(in, nullptr, false, true);
  ControllerChoice c;
  if (j.is_discarded() || !j.contains("controller")) return c;
  c.name = j["controller"].value("name", "");
  if (j["controller"].contains("settings")) c.settings = j["controller"]["settings"];
  return c;
}

// A settings value as apply_setting text (the daemon's config.cpp rule, for --controller-set).
inline std::string setting_text(const json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  if (v.is_array()) {
    std::string s;
    // Appended, not "," + dump(): GCC 12 at -O3 reports a false -Wrestrict for that (PR 105329).
    for (const auto& e : v) {
      if (!s.empty()) s += ',';
      s += e.dump();
    }
    return s;
  }
  return v.dump();
}

// Cut-off of the estimator's velocity filter for a period (below Nyquist: 10 Hz at 20 ms).
inline double cutoff_for(int64_t period_us) {
  return period_us >= 10000 ? 10.0 : 30.0;
}

inline json daemon_config(const ControllerChoice& c, int64_t period_us, const std::string& iface,
                          const std::string& dir, const std::vector<double>& x0) {
  json settings = c.settings;
  return {
      {"bus",
       {{"interface", iface},
        {"sim", {{"mode", "lockstep"}, {"x0", x0}, {"hold_until_enabled", true}}}}},
      {"loop", {{"period_us", period_us}, {"collect_fraction", 0.9}, {"start_armed", true}}},
      // SCHED_FIFO where allowed (root in the test VM, CI): fewer skipped periods on a loaded
      // host; when refused the daemon reports it and runs on.
      {"rt", {{"fifo_priority", 50}, {"lock_memory", false}}},
      {"controller", {{"name", c.name}, {"settings", settings}}},
      // Generous fault limits: a loaded machine or the TCG guest runs late now and then; the
      // comparison is about control, not timing.
      {"faults",
       {{"pdo_missing_cycles", 8},
        {"heartbeat_timeout_ms", 2000},
        {"overrun_limit", 1000000},
        {"enable_timeout_ms", 10000}}},
      {"estimator", {{"velocity_cutoff_hz", cutoff_for(period_us)}}},
      {"metrics", {{"settle_s", kSettleS}, {"window_s", kWindowS}}},
      {"persistence", {{"state_dir", dir + "/state"}, {"save_interval_s", 0}}},
      {"status", {{"socket", dir + "/rigdrive.sock"}, {"control_group", "root"}}},
  };
}

inline json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) return nullptr;
  const json j = json::parse(in, nullptr, false);
  return j.is_discarded() ? json() : j;
}

// After arm: waits for the metrics window to complete (a FAULT ends the wait at once, so the
// failure says why instead of timing out), then checks that the loop is RUNNING and that pid
// tracks the paper's 5 rpm reference over the bus (rotor speed error < 10 % of it, the rig
// whirling, no fault periods). `logs` is appended to every failure.
// Returns the metrics ({} when the window never completed).
inline json expect_pid_tracks_over_the_bus(const std::string& sock, int timeout_ms,
                                           const std::function<std::string()>& logs) {
  const json s = wait_status(
      sock,
      [](const json& j) {
        return j["metrics"].value("complete", false) || j.value("state", "") == "FAULT";
      },
      timeout_ms);
  if (!(s.is_object() && s["metrics"].value("complete", false))) {
    ADD_FAILURE() << "the metrics window never completed: " << s.dump() << logs();
    return json::object();
  }
  EXPECT_EQ(s.value("state", ""), "RUNNING") << s.dump() << logs();
  const json& m = s["metrics"];
  EXPECT_LT(m["rms_speed_err_alpha"].get<double>(), 0.1 * 0.5235987755982988) << m.dump();
  EXPECT_GT(m["rms_rho_m"].get<double>(), 1e-3) << m.dump();
  EXPECT_EQ(m["fault_periods"], 0) << m.dump();
  return m;
}

// bus.canopen of the simulator's three CANopen slaves (EDS files in eds_dir, their identities):
// rigdrived boots them by SDO before its loop starts.
inline json canopen_bus(const std::string& eds_dir, int sdo_timeout_ms) {
  return {
      {"boot", true},
      {"sdo_timeout_ms", sdo_timeout_ms},
      {"nodes",
       {{"drive",
         {{"eds", eds_dir + "/rig_drive.eds"},
          {"device_type", 0x00020192},
          {"vendor_id", 0x0E5D},
          {"product_code", 0x402},
          {"revision", 0x00010000}}},
        {"encoder", {{"eds", eds_dir + "/rig_encoder.eds"}, {"product_code", 0x406}}},
        {"displacement", {{"eds", eds_dir + "/rig_displacement.eds"}, {"product_code", 0x404}}}}}};
}

struct DaemonRun {
  json metrics;      // --metrics-json file
  json last_status;  // status when the window was complete
  int exit_code = -1;
  std::string log;
};

// Runs rigdrived with `cfg` (start_armed) until its metrics window is complete, then SIGTERM.
inline DaemonRun run_daemon_window(const std::string& rigdrived, const json& cfg,
                                   const std::string& dir, int timeout_ms) {
  DaemonRun r;
  Rigdrived d(rigdrived, dir, cfg, {"--metrics-json", dir + "/metrics.json"});
  // A FAULT ends the run too: the caller reports its causes.
  const auto done = [](const json& s) {
    return s["metrics"].value("complete", false) || in_state(s, "FAULT");
  };
  const json s = d.wait_status(done, timeout_ms, 100);
  if (s.is_object() && done(s)) r.last_status = s;
  const auto rc = d.stop(30000);
  r.exit_code = rc ? *rc : -1;
  r.metrics = read_json_file(dir + "/metrics.json");
  r.log = d.log_tail();
  return r;
}

inline json run_offline(const std::string& sim, const ControllerChoice& c, int64_t period_us,
                        const std::vector<double>& x0, const std::string& dir) {
  const double t = static_cast<double>(period_us) * 1e-6;
  std::ostringstream ts, ws, xs;
  ts.precision(17);
  ts << t;
  ws << kWindowS;
  for (std::size_t i = 0; i < x0.size(); ++i) xs << (i ? "," : "") << x0[i];
  std::vector<std::string> argv{sim,
                                "offline",
                                "--controller",
                                c.name,
                                "--dt-control",
                                ts.str(),
                                "--controller-set",
                                "period_s=" + ts.str(),
                                "--duration",
                                ws.str(),
                                "--x0",
                                xs.str(),
                                "--metrics-json",
                                dir + "/offline.json"};
  for (const auto& [k, v] : c.settings.items()) {
    argv.push_back("--controller-set");
    argv.push_back(k + "=" + setting_text(v));
  }
  Child p(argv, dir + "/offline.log");
  const auto rc = p.wait_for(120000);
  if (!rc || *rc != 0) return nullptr;
  return read_json_file(dir + "/offline.json");
}

// The required agreement: within 1 %, or within an absolute floor where the figures are tiny.
// Both ends run in lock-step, so what is left is the PDO quantisation and the estimator (seen:
// 4-5 digits); the floors are a few quanta (6 µrad/s, 1 nm, 0.1 mN·m per count).
inline void expect_agree(const json& offline, const json& bus, const std::string& what) {
  ASSERT_TRUE(bus.contains("metrics_s")) << what;
  EXPECT_NEAR(bus["metrics_s"].get<double>(), kWindowS, 1e-9) << what << ": not the window";
  EXPECT_NEAR(offline["sim_seconds"].get<double>(), kWindowS, 1e-9) << what << ": offline length";
  struct Rule {
    const char* name;
    double floor;
  };
  const Rule rules[] = {{"rms_speed_err_alpha", 1e-4}, {"rms_rho_m", 1e-5}, {"rms_u", 1e-4}};
  for (const auto& r : rules) {
    ASSERT_TRUE(offline.contains(r.name) && bus.contains(r.name)) << what << ": " << r.name;
    const double a = offline[r.name].get<double>();
    const double b = bus[r.name].get<double>();
    ASSERT_TRUE(std::isfinite(a) && std::isfinite(b)) << what << ": " << r.name;
    const double diff = std::abs(a - b);
    EXPECT_TRUE(diff <= 0.01 * std::abs(a) || diff <= r.floor)
        << what << ": " << r.name << " offline " << a << " vs bus " << b << " (differ by " << diff
        << ", allowed max(1 % = " << 0.01 * std::abs(a) << ", " << r.floor << "))";
  }
}

}  // namespace rigdrive::test
