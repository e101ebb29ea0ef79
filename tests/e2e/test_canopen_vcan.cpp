// The CANopen boot over real SocketCAN (label vcan: natively or in the test VM): rigdrive-sim run
// --canopen-eds makes the simulator's nodes CANopen slaves with vendor defaults on vcan, rigdrived
// with bus.canopen.boot boots them by SDO (identity, heartbeats, PDO remapping, CST, torque
// scaling) before its loop starts, then controls the rig on the PDOs it mapped itself: DISARMED,
// arm, RUNNING with the sensors flowing and the speed tracked, SIGTERM, exit 0. Before arm, one
// `sdo_read` of the drive's 0x6060 through the loop's SDO relay.
#include <gtest/gtest.h>

#include <cmath>

#include "bus_run.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace rigdrive::test;

namespace {
constexpr int64_t kPeriodUs = 20000;

}  // namespace

TEST(CanopenVcan, RigdrivedBootsTheSimulatorsSlavesBySdoAndControlsTheRig) {
  const std::string iface = env_or("RIGDRIVE_VCAN", "vcan0");
  const std::string dir = make_temp_dir("rigdrive-canopen-vcan");
  ASSERT_FALSE(dir.empty());
  const std::string eds = RIGDRIVE_EDS_DIR;
  json cfg = daemon_config({"pid"}, kPeriodUs, iface, dir, kPaperX0);
  cfg["loop"]["start_armed"] = false;
  cfg["metrics"]["window_s"] = 4.0;
  cfg["bus"].erase("sim");
  cfg["bus"]["canopen"] = canopen_bus(eds, 1000);
  const json sim_cfg = {{"plant", {{"x0", kPaperX0}}}, {"hold_until_enabled", true}};
  std::ofstream(dir + "/sim.json") << sim_cfg.dump(2);

  Child sim({RIGDRIVE_SIM_BIN, "run", "--bus", iface, "--lockstep", "--period-us",
             std::to_string(kPeriodUs), "--rpdo-timeout-ms", "1000", "--config", dir + "/sim.json",
             "--canopen-eds", eds},
            dir + "/sim.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the slaves are listening
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const auto logs = [&] {
    return "\n--- rigdrived ---\n" + d.log_tail(6000) + "\n--- sim ---\n" + sim.log_tail(3000);
  };

  json s = d.wait_status(state_is("DISARMED"), 60000);
  ASSERT_EQ(s.value("state", ""), "DISARMED") << s.dump() << logs();
  const std::string boot_log = d.log_tail(20000);
  for (const char* node : {"drive (node 0x10): booted", "encoder (node 0x20): booted",
                           "displacement (node 0x30): booted"})
    EXPECT_NE(boot_log.find(node), std::string::npos) << node << logs();
  // Commissioning over real SocketCAN: the SDO relay of the loop, the kernel filter passing
  // 0x590. The boot wrote 0x6060 = 10.
  const json sdo = d.call("sdo_read", {{"node", "drive"}, {"index", "0x6060"}, {"sub", 0}}, 10000);
  ASSERT_TRUE(sdo.contains("result")) << sdo.dump() << logs();
  EXPECT_EQ(sdo["result"]["value"], 10) << sdo.dump();
  const json r = d.call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  // The remapped PDOs carry the sensors: pid tracks the 5 rpm reference as over the fixed layout.
  const json m = expect_pid_tracks_over_the_bus(d.sock(), 120000, logs);
  if (m.empty()) return;

  const auto rc = d.stop(30000);
  ASSERT_TRUE(rc.has_value()) << logs();
  EXPECT_EQ(*rc, 0) << logs();
  (void)sim.stop(10000);
  if (!HasFailure()) fs::remove_all(dir);
}

// config/rigdrive-cia406.json's devices over real vcan: `rigdrive-sim run --devices FILE` plays
// the four nodes that rigdrived config describes (a CiA 406 encoder of 16384 units per turn, the
// probes as two CiA 404 nodes 0x30 and 0x31), rigdrived boots all four from their EDS, reads
// their units and tracks with them.
TEST(CanopenVcan, TheCia406ConfigsFourDevicesAreBootedAndTrackedOverVcan) {
  const std::string iface = env_or("RIGDRIVE_VCAN", "vcan0");
  const std::string dir = make_temp_dir("rigdrive-canopen-vcan-cia406");
  ASSERT_FALSE(dir.empty());
  const std::string config_dir =
      std::filesystem::path(RIGDRIVE_EXAMPLE_CONFIG).parent_path().string();
  const json shipped =
      json::parse(std::ifstream(config_dir + "/rigdrive-cia406.json"), nullptr, true, true);
  ASSERT_TRUE(shipped.is_object());
  json cfg = daemon_config({"pid"}, kPeriodUs, iface, dir, kPaperX0);
  cfg["loop"]["start_armed"] = false;
  cfg["loop"]["lockstep"] = true;
  cfg["metrics"]["window_s"] = 4.0;
  cfg["bus"].erase("sim");
  for (const char* k : {"displacement_y_node", "signals"}) cfg["bus"][k] = shipped["bus"][k];
  cfg["bus"]["canopen"] = shipped["bus"]["canopen"];
  cfg["bus"]["canopen"]["sdo_timeout_ms"] = 1000;  // the TCG guest
  for (auto& [role, n] : cfg["bus"]["canopen"]["nodes"].items())
    n["eds"] = config_dir + "/" + n["eds"].get<std::string>();
  ASSERT_TRUE(cfg["bus"]["canopen"]["nodes"].contains("displacement_y")) << cfg.dump();
  std::ofstream(dir + "/devices.json") << cfg.dump(2);
  const json sim_cfg = {{"plant", {{"x0", kPaperX0}}}, {"hold_until_enabled", true}};
  std::ofstream(dir + "/sim.json") << sim_cfg.dump(2);

  Child sim({RIGDRIVE_SIM_BIN, "run", "--bus", iface, "--lockstep", "--period-us",
             std::to_string(kPeriodUs), "--rpdo-timeout-ms", "1000", "--config", dir + "/sim.json",
             "--devices", dir + "/devices.json"},
            dir + "/sim.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the slaves are listening
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const auto logs = [&] {
    return "\n--- rigdrived ---\n" + d.log_tail(6000) + "\n--- sim ---\n" + sim.log_tail(3000);
  };

  const json s = d.wait_status(state_is("DISARMED"), 60000);
  ASSERT_EQ(s.value("state", ""), "DISARMED") << s.dump() << logs();
  const std::string boot_log = d.log_tail(20000);
  for (const char* node :
       {"drive (node 0x10): booted", "encoder (node 0x20): booted",
        "displacement (node 0x30): booted", "displacement_y (node 0x31): booted"})
    EXPECT_NE(boot_log.find(node), std::string::npos) << node << logs();
  const json& co = s["canopen"];
  EXPECT_DOUBLE_EQ(co["encoder"]["device_units"]["stator_angle"]["si_per_count"].get<double>(),
                   2 * M_PI / 16384)
      << co.dump();
  EXPECT_NEAR(co["displacement"]["device_units"]["rotor_x"]["si_per_count"].get<double>(), 1e-6,
              1e-18);
  EXPECT_NEAR(co["displacement_y"]["device_units"]["rotor_y"]["si_per_count"].get<double>(), 1e-6,
              1e-18);
  const json r = d.call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  // rms rho > 1 mm in the check: both probe nodes' samples reach the estimator.
  const json m = expect_pid_tracks_over_the_bus(d.sock(), 120000, logs);
  if (m.empty()) return;
  const json st = d.wait_status([](const json&) { return true; }, 5000);
  EXPECT_TRUE(st["nodes"]["displacement_y"].value("alive", false)) << st["nodes"].dump();
  EXPECT_EQ(st["bus"].value("decode_rejected", -1), 0) << st["bus"].dump();

  const auto rc = d.stop(30000);
  ASSERT_TRUE(rc.has_value()) << logs();
  EXPECT_EQ(*rc, 0) << logs();
  (void)sim.stop(10000);
  if (!HasFailure()) fs::remove_all(dir);
}
