// rigdrived --bus sim (the embedded simulator bus), natively at 1 ms: start-up to DISARMED, arm
// over the status socket, RUNNING, pid tracks, the run metrics carry the offline closed loop's
// names, SIGTERM stops cleanly with the --metrics-json file written. Bad bus.sim / metrics options
// exit 2 with a message naming the key, before anything starts.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "bus_run.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace rigdrive::test;

namespace {
std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, sep)) out.push_back(field);
  return out;
}

// --record FILE: offline's first ten columns plus the state, one row per cycle on the period
// grid, the torque inside the limit, and the RUNNING rows tracking as the metrics say.
void check_record(const std::string& path, double period_s, const std::string& log) {
  std::ifstream in(path);
  ASSERT_TRUE(in.good()) << path << " not written" << log;
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "t,rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot,u,state");
  std::size_t rows = 0, running = 0, off_grid = 0;
  double t_prev = -1.0;
  bool ordered = true;
  while (std::getline(in, line)) {
    const auto f = split(line, ',');
    ASSERT_EQ(f.size(), 11u) << "row " << rows + 1 << ": " << line;
    const double t = std::stod(f[0]);
    const double u = std::stod(f[9]);
    ordered = ordered && t > t_prev;
    const double k = t / period_s;
    if (std::abs(k - std::round(k)) > 1e-6) ++off_grid;
    EXPECT_LE(std::abs(u), 0.1 + 1e-12) << line;
    if (f[10] == "RUNNING") ++running;
    t_prev = t;
    ++rows;
  }
  EXPECT_TRUE(ordered) << "time not increasing";
  EXPECT_EQ(off_grid, 0u) << "rows off the period grid";
  EXPECT_GT(running, 3000u) << "fewer RUNNING rows than the 3 s metrics window";
  EXPECT_GT(rows, running);  // DISARMED before, STOPPING after
  // The log's row count is the file's.
  EXPECT_NE(log.find("--record: " + std::to_string(rows) + " rows written"), std::string::npos)
      << log;
}
}  // namespace

TEST(RigdrivedSim, OneMillisecondRunTracksWithPidAndStopsOnSigterm) {
  const std::string dir = make_temp_dir("rigdrive-sim-e2e");
  ASSERT_FALSE(dir.empty());
  json cfg = daemon_config({"pid"}, 1000, "sim", dir, kPaperX0);
  cfg["loop"]["start_armed"] = false;
  cfg["metrics"]["window_s"] = 3.0;
  Rigdrived d(RIGDRIVED_BIN, dir, cfg,
              {"--metrics-json", dir + "/metrics.json", "--record", dir + "/run.csv"});

  json s = d.wait_status(state_is("DISARMED"), 20000);
  ASSERT_TRUE(in_state(s, "DISARMED")) << s.dump() << d.log_tail();
  EXPECT_EQ(s["metrics"]["running_cycles"], 0);
  const json r = d.call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump();
  s = d.wait_status(state_is("RUNNING"), 10000);
  ASSERT_TRUE(in_state(s, "RUNNING")) << s.dump() << d.log_tail();
  s = d.wait_status([](const json& j) { return j["metrics"].value("complete", false); }, 30000);
  ASSERT_TRUE(s.is_object() && s["metrics"].value("complete", false)) << s.dump() << d.log_tail();
  EXPECT_TRUE(in_state(s, "RUNNING")) << s.dump();
  EXPECT_EQ(s["timing"]["period_us"].get<int64_t>(), 1000) << "not the 1 ms loop";
  const json& m = s["metrics"];
  EXPECT_NEAR(m["metrics_s"].get<double>(), 3.0, 1e-9) << "not the configured window";
  // 5 rpm reference: pid keeps the rotor speed error under 10 % of it after settling.
  EXPECT_LT(m["rms_speed_err_alpha"].get<double>(), 0.1 * 0.5235987755982988) << m.dump();
  EXPECT_LT(m["rms_speed_err_theta"].get<double>(), 0.1 * 0.5235987755982988) << m.dump();
  EXPECT_GT(m["rms_u"].get<double>(), 0.0);
  EXPECT_LE(m["max_abs_u"].get<double>(), 0.1 + 1e-12);
  EXPECT_EQ(m["fault_periods"], 0);
  EXPECT_GT(m["rms_rho_m"].get<double>(), 0.0);
  EXPECT_LE(m["max_rho_m"].get<double>(), 0.019 + 1e-6);  // never beyond where it was held

  // SIGTERM: ramp, disable, exit 0, metrics file = the frozen window.
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << "rigdrived did not stop" << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  const json file = read_json_file(dir + "/metrics.json");
  ASSERT_TRUE(file.is_object()) << d.log_tail();
  for (const char* k : {"rms_speed_err_alpha", "rms_rho_m", "rms_u", "max_abs_u", "rms_du_dt"})
    EXPECT_DOUBLE_EQ(file[k].get<double>(), m[k].get<double>()) << k << " changed after the window";

  check_record(dir + "/run.csv", 1e-3, d.log_tail(20000));

  // The same metric names as `rigdrive-sim offline --metrics-json`.
  const json off = run_offline(RIGDRIVE_SIM_BIN, {"pid"}, 1000, kPaperX0, dir);
  ASSERT_TRUE(off.is_object());
  for (const char* k : {"rms_speed_err_theta", "rms_speed_err_alpha", "max_abs_u", "rms_u",
                        "rms_du_dt", "theta_f_norm", "theta_g_norm", "fault_periods", "rms_rho_m",
                        "rms_radial_dev_m", "max_rho_m", "stick_slip_severity", "stuck_fraction",
                        "bit_speed_peak_ratio", "bit_speed_mean_rad_s", "rms_torque_nm"}) {
    EXPECT_TRUE(off.contains(k)) << "offline lacks " << k;
    EXPECT_TRUE(file.contains(k)) << "rigdrived lacks " << k;
  }
  fs::remove_all(dir);
}

TEST(RigdrivedSim, BadSimOptionsExit2NamingTheKey) {
  const std::string dir = make_temp_dir("rigdrive-sim-bad");
  ASSERT_FALSE(dir.empty());
  struct Case {
    json bus_sim;  // merged into bus.sim (null: use `other`)
    json other;    // merged at top level
    std::string key;
  };
  const std::vector<Case> cases{
      {{{"mode", "fast"}}, nullptr, "bus.sim.mode"},
      {{{"x0", {0.019, 0, 0}}}, nullptr, "bus.sim.x0"},
      {{{"x0", {0.0, 0, 0, 0, 0, 0, 0, 0}}}, nullptr, "bus.sim.x0"},
      {{{"x0", {0.019, 0, "a", 0, 0, 0, 0, 0}}}, nullptr, "bus.sim.x0"},
      {{{"seed", -1}}, nullptr, "bus.sim.seed"},
      {{{"realtime_step_us", 5}}, nullptr, "bus.sim.realtime_step_us"},
      {{{"drive_rated_torque_nm", 0.0}}, nullptr, "bus.sim.drive_rated_torque_nm"},
      {{{"drive_rated_torque_nm", 0.5}},
       nullptr,
       "bus.sim.drive_rated_torque_nm: needs bus.canopen.boot"},
      {{{"hold_until_enabled", "yes"}}, nullptr, "bus.sim.hold_until_enabled"},
      {{{"rig", {{"lateral", false}}}, {"x0", {0, 0, 0, 0, 0, 0, 0, 0}}},
       nullptr,
       "bus.sim.rig: lateral is false but the rig's is true"},
      {{{"speed", 2}}, nullptr, "bus.sim.speed"},
      {{{"params", {{"K_torque", 1.0}}}}, nullptr, "bus.sim.params.K_torque"},
      {{{"params", {{"m", -1.0}}}}, nullptr, "bus.sim.params.m"},
      {{{"params", {{"m", "heavy"}}}}, nullptr, "bus.sim.params.m"},
      {{{"sensors", {{"delay_periods", 99}}}}, nullptr, "bus.sim.sensors.delay_periods"},
      {{{"sensors", {{"colour", 1}}}}, nullptr, "bus.sim.sensors.colour"},
      {nullptr, {{"metrics", {{"window_s", 1.0}, {"settle_s", 2.0}}}}, "metrics.settle_s"},
      {nullptr, {{"metrics", {{"window_s", -1.0}}}}, "metrics.window_s"},
  };
  for (const auto& c : cases) {
    json cfg = daemon_config({"pid"}, 1000, "sim", dir, kPaperX0);
    if (!c.bus_sim.is_null()) cfg["bus"]["sim"].update(c.bus_sim);
    if (!c.other.is_null()) cfg.update(c.other);
    std::ofstream(dir + "/bad.json") << cfg.dump(2);
    fs::remove(dir + "/out.log");
    Child p({RIGDRIVED_BIN, "--check-config", dir + "/bad.json"}, dir + "/out.log");
    const auto rc = p.wait_for(20000);
    ASSERT_TRUE(rc.has_value());
    EXPECT_EQ(*rc, 2) << c.key << ": " << p.log_tail();
    EXPECT_NE(p.log_tail().find(c.key), std::string::npos)
        << "message does not name " << c.key << ": " << p.log_tail();
  }
  // A real start with a bad option: exit 2, nothing started (no status socket).
  json cfg = daemon_config({"pid"}, 1000, "sim", dir, kPaperX0);
  cfg["bus"]["sim"]["params"] = {{"K_torque", 1.0}};
  std::ofstream(dir + "/bad.json") << cfg.dump(2);
  Child p({RIGDRIVED_BIN, "--config", dir + "/bad.json", "--foreground"}, dir + "/start.log");
  const auto rc = p.wait_for(20000);
  ASSERT_TRUE(rc.has_value());
  EXPECT_EQ(*rc, 2) << p.log_tail();
  EXPECT_FALSE(fs::exists(dir + "/rigdrive.sock"));
  fs::remove_all(dir);
}
