// End to end on real vcan (labelled vcan: runs natively or in scripts/vcan-vm): rigdrive-sim run
// and rigdrived on the bus, talking through the status socket like an operator.
//   RUNNING reached, status answers, metrics finite, torque within limits;
//   kill -9 of the simulator → FAULT with torque 0 within 10 cycles;
//   simulator restarted + reset → RUNNING;  SIGTERM → exit 0 and the Θ file written;
//   a second start restores that Θ.
// Under TCG emulation timers run several ms late now and then, so the loop period is long
// (20 ms) and the test asserts function, never timing.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "daemon_fixture.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace rigdrive::test;

namespace {
class E2e : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = make_temp_dir("rigdrive-e2e");
    ASSERT_FALSE(dir.empty());
    sock = dir + "/rigdrive.sock";
    state = dir + "/state";
    iface = env_or("RIGDRIVE_VCAN", "vcan0");
    cfg = {
        {"bus", {{"interface", iface}}},
        // Long period and a late collection deadline: under TCG the guest runs ~15x slower and
        // its timers fire several ms late now and then.
        {"loop", {{"period_us", 20000}, {"collect_fraction", 0.9}, {"start_armed", false}}},
        {"rt", {{"fifo_priority", 0}, {"lock_memory", false}}},
        {"controller", {{"name", "afhinf-nominal"}}},
        {"faults",
         {{"pdo_missing_cycles", 8},  // required: FAULT within 10 cycles
          {"heartbeat_timeout_ms", 1500},
          {"overrun_limit", 100000},
          {"enable_timeout_ms", 10000}}},
        {"estimator", {{"velocity_cutoff_hz", 10.0}}},  // below the 25 Hz Nyquist rate
        {"persistence", {{"state_dir", state}, {"save_interval_s", 0}}},
        {"status", {{"socket", sock}, {"control_group", "root"}}},
    };
    // The simulator starts whirling (phi_dot = 0.5 rad/s): from the paper's state at rest, zero
    // torque (DISARMED, FAULT) takes the orbit through rho = 0 within 0.26 s, where the polar
    // model is singular and the simulator stops. With orbital angular momentum the centrifugal
    // barrier keeps rho above ~1.6 mm however long the drive stays off.
    const json sim_cfg = {{"plant", {{"x0", {0.019, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0}}}}};
    std::ofstream(dir + "/sim.json") << sim_cfg.dump(2);
  }
  void TearDown() override {
    daemon.reset();
    sim.reset();
    if (!HasFailure()) fs::remove_all(dir);
  }

  void start_sim() {
    sim = std::make_unique<Child>(
        std::vector<std::string>{RIGDRIVE_SIM_BIN, "run", "--bus", iface, "--lockstep",
                                 "--period-us", "20000", "--rpdo-timeout-ms", "1000", "--config",
                                 dir + "/sim.json", "--fixed-layout"},
        dir + "/sim.log");
  }
  // Writes cfg to dir/rigdrive.json (the same file each time) and starts rigdrived on it.
  void start_daemon() { daemon = std::make_unique<Rigdrived>(RIGDRIVED_BIN, dir, cfg); }
  std::string logs() const {
    return "\n--- rigdrived log ---\n" + (daemon ? daemon->log_tail() : "") +
           "\n--- sim log ---\n" + (sim ? sim->log_tail() : "");
  }
  double saved_theta_f_norm() const {
    std::ifstream in(state + "/theta.json");
    const json j = json::parse(in, nullptr, false);
    if (j.is_discarded() || !j.contains("theta_f")) return -1.0;
    double s = 0;
    for (double v : j["theta_f"]) s += v * v;
    return std::sqrt(s);
  }

  std::string dir, sock, state, iface;
  json cfg;
  std::unique_ptr<Child> sim;
  std::unique_ptr<Rigdrived> daemon;
};
}  // namespace

TEST_F(E2e, RunFaultResetStopRestore) {
  start_sim();
  start_daemon();
  json s = daemon->wait_status(state_is("DISARMED"), 60000);
  ASSERT_TRUE(in_state(s, "DISARMED")) << s.dump() << logs();

  json r = daemon->call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  s = daemon->wait_status(state_is("RUNNING"), 30000);
  ASSERT_TRUE(in_state(s, "RUNNING")) << s.dump() << logs();

  // Let it control for a while (rig time: the simulator is in lock-step with our SYNCs).
  s = daemon->wait_status(
      [](const json& j) { return j["metrics"]["running_s"].get<double>() > 3.0; }, 120000);
  ASSERT_TRUE(in_state(s, "RUNNING")) << s.dump() << logs();
  for (const auto& v : s["x"]) EXPECT_TRUE(v.is_number()) << s["x"].dump();
  for (const auto& [k, v] : s["metrics"].items()) {
    if (k == "complete") continue;  // the window flag
    ASSERT_TRUE(v.is_number()) << k;
    EXPECT_TRUE(std::isfinite(v.get<double>())) << k;
  }
  EXPECT_LE(s["metrics"]["max_abs_u"].get<double>(), 0.1 + 1e-12);
  EXPECT_LE(std::abs(s["u_nm"].get<double>()), 0.1 + 1e-12);
  EXPECT_GT(s["timing"]["cycles"].get<uint64_t>(), 100u);  // 3 s at 20 ms

  // kill -9 of the simulator: FAULT, zero torque, detected within 10 cycles.
  sim->signal(SIGKILL);
  ASSERT_TRUE(sim->wait_for(5000).has_value());
  s = daemon->wait_status(state_is("FAULT"), 10000);
  ASSERT_TRUE(in_state(s, "FAULT")) << s.dump() << logs();
  EXPECT_EQ(s["u_nm"].get<double>(), 0.0);
  EXPECT_LE(s["fault"]["after_cycles"].get<int64_t>(), 10) << s["fault"].dump();
  EXPECT_FALSE(s["fault"]["causes"].empty());

  // Restart the simulator and wait until it is on the bus (its banner follows the bus open; a
  // sanitizer build in the emulated guest takes over a second to start). A reset before that
  // would be accepted on the killed simulator's last heartbeats, still within the timeout, and
  // end in a heartbeat timeout: that is the daemon doing its job, not a recovery.
  const auto banners = [&] {
    const std::string log = sim->log_tail(1 << 16);
    std::size_t n = 0;
    for (auto p = log.find("rigdrive-sim run: drive"); p != std::string::npos;
         p = log.find("rigdrive-sim run: drive", p + 1))
      ++n;
    return n;
  };
  start_sim();
  for (int i = 0; i < 300 && banners() < 2; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_GE(banners(), 2u) << "the restarted simulator did not come up" << logs();
  // Reset is accepted once its heartbeats are back.
  bool reset_ok = false;
  for (int i = 0; i < 100 && !reset_ok; ++i) {
    r = daemon->call("reset");
    reset_ok = r.contains("result");
    if (!reset_ok) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ASSERT_TRUE(reset_ok) << r.dump() << logs();
  s = daemon->wait_status(state_is("RUNNING"), 60000);
  ASSERT_TRUE(in_state(s, "RUNNING")) << s.dump() << logs();
  const double norm_running = s["theta_f_norm"].get<double>();
  EXPECT_TRUE(std::isfinite(norm_running));

  // SIGTERM: ramp down, disable, persist Θ, exit 0.
  const auto rc = daemon->stop(30000);
  ASSERT_TRUE(rc.has_value()) << "rigdrived did not exit" << logs();
  EXPECT_EQ(*rc, 0) << logs();
  const double saved = saved_theta_f_norm();
  ASSERT_GT(saved, 0.0) << "no valid theta.json" << logs();

  // A second start restores that Θ.
  start_daemon();
  s = daemon->wait_status([](const json& j) { return j.contains("persistence"); }, 60000);
  ASSERT_TRUE(s.is_object()) << logs();
  EXPECT_EQ(s["persistence"]["restore"]["status"], "loaded") << s["persistence"].dump();
  EXPECT_NEAR(s["theta_f_norm"].get<double>(), saved, 1e-9 * std::max(1.0, saved));
  const auto rc2 = daemon->stop(30000);
  ASSERT_TRUE(rc2.has_value()) << logs();
  EXPECT_EQ(*rc2, 0) << logs();
}
