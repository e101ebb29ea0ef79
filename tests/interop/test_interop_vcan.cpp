// Interoperability with an independent CANopen stack (issue 12 item 6; label vcan: natively or in
// the test VM). The drive node 0x10 is played by node-canopen (npm `canopen` over npm
// `socketcan`, tests/interop/drive.js: CiA 301 device from config/eds/rig_drive.eds with a small
// CiA 402 machine and torque response); the plant stays in `rigdrive-sim run --external-drive`,
// coupled to that drive by the motor shaft frames on a second bus (docs/can-protocol.md, "The
// motor shaft"). rigdrived boots all three nodes by SDO, reaches RUNNING and tracks the speed
// with pid through the JS drive's PDOs. The drive's report shows what the boot wrote.
//
// Fails (never skips) when node, the npm modules (scripts/setup.sh runs `npm ci` in
// tests/interop) or the second vcan interface are missing. docs/interop.md.
#include <gtest/gtest.h>
#include <net/if.h>
#include <sched.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>

#include "../e2e/bus_run.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace rigdrive::test;

namespace {
constexpr int64_t kPeriodUs = 20000;

// The node binary: $RIGDRIVE_NODE, else `node` on PATH; empty when there is none.
std::string find_node() {
  if (const char* n = std::getenv("RIGDRIVE_NODE"); n != nullptr && *n != '\0')
    return ::access(n, X_OK) == 0 ? std::string(n) : std::string();
  const char* path = std::getenv("PATH");
  std::stringstream ss(path != nullptr ? path : "");
  std::string dir;
  while (std::getline(ss, dir, ':')) {
    const std::string p = (dir.empty() ? std::string(".") : dir) + "/node";
    if (::access(p.c_str(), X_OK) == 0) return p;
  }
  return {};
}

bool wait_for_file(const std::string& path, int timeout_ms, Child& owner) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < until) {
    if (fs::exists(path)) return true;
    if (owner.wait_for(0).has_value()) return false;  // died
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

// Each missing piece is a failure naming what to do (never a skip).
void expect_interop_preconditions(const std::string& node, const std::string& shaft_iface) {
  ASSERT_FALSE(node.empty()) << "no `node` on PATH (nor $RIGDRIVE_NODE): run scripts/setup.sh "
                                "(installs Debian's nodejs/npm when missing)";
  const std::string interop = RIGDRIVE_INTEROP_DIR;
  for (const char* f :
       {"/node_modules/canopen/package.json", "/node_modules/socketcan/build/Release/can.node"}) {
    ASSERT_TRUE(fs::exists(interop + f))
        << interop + f << " is missing: run scripts/setup.sh (npm ci in tests/interop)";
  }
  ASSERT_NE(::if_nametoindex(shaft_iface.c_str()), 0u)
      << "no interface " << shaft_iface << " for the shaft bus ($RIGDRIVE_VCAN_SHAFT; the test "
      << "VM has vcan0 and vcan1)";
}

// The node harness's command line: SCHED_FIFO prio (chrt, when there) and node's own flags
// ($RIGDRIVE_INTEROP_NODE_FLAGS, default --jitless: V8's generated code is self-modifying code to
// the emulator, every JIT write throws away translated blocks; the interpreter is cheaper there).
std::vector<std::string> node_argv(const std::string& node, bool chrt, int prio) {
  std::vector<std::string> argv;
  if (chrt) argv = {"/usr/bin/chrt", "-f", std::to_string(prio)};
  argv.push_back(node);
  std::stringstream flags(env_or("RIGDRIVE_INTEROP_NODE_FLAGS", "--jitless"));
  for (std::string f; flags >> f;) argv.push_back(f);
  return argv;
}

// This thread (and so its children) on the CPU it runs on; returns another CPU for rigdrived's
// RT thread, or -1 (`all` gets the mask to restore).
int pin_to_this_cpu(cpu_set_t& all) {
  sched_getaffinity(0, sizeof all, &all);
  const int here = std::max(0, sched_getcpu());
  int other = -1;
  for (int c = 0; c < CPU_SETSIZE && other < 0; ++c)
    if (c != here && CPU_ISSET(c, &all)) other = c;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(here, &one);
  sched_setaffinity(0, sizeof one, &one);
  return other;
}

// rigdrived's config for an interop run, and the simulator's (the paper's x0, held until the drive
// is enabled) written to dir/sim.json.
json interop_config(const ControllerChoice& ctl, const std::string& iface, const std::string& dir) {
  json cfg = daemon_config(ctl, kPeriodUs, iface, dir, kPaperX0);
  cfg["loop"]["start_armed"] = false;
  // The loop in lock-step (docs/daemon.md, "Lock-step loop"): the node is node.js in an emulated
  // guest, which a loaded host starves for 100s of ms (all three nodes' PDOs 150 ms late, seen);
  // waited for instead of faulted on, such a stall slows the run and changes nothing it checks.
  // The protocol is what this test is about; the loop's timing has the vcan fault tests.
  cfg["loop"]["lockstep"] = true;
  cfg["metrics"]["window_s"] = 4.0;
  cfg["bus"].erase("sim");
  cfg["bus"]["canopen"] = canopen_bus(RIGDRIVE_EDS_DIR, 1000);
  cfg["bus"]["canopen"]["boot_timeout_ms"] = 10000;  // node's event loop under TCG
  const json sim_cfg = {{"plant", {{"x0", kPaperX0}}}, {"hold_until_enabled", true}};
  std::ofstream(dir + "/sim.json") << sim_cfg.dump(2);
  return cfg;
}

// The simulator in lock-step with the shipped EDS, one of its nodes external (external_option:
// --external-drive or --external-encoder) on the shaft bus; SCHED_FIFO 45 (above the node
// harness: on the shared CPU it must not hold the simulator off) when chrt is there.
std::vector<std::string> sim_argv(bool chrt, const std::string& iface, const std::string& dir,
                                  const char* external_option, const std::string& shaft_iface) {
  std::vector<std::string> argv;
  if (chrt) argv = {"/usr/bin/chrt", "-f", "45"};
  argv.insert(argv.end(),
              {RIGDRIVE_SIM_BIN, "run", "--bus", iface, "--lockstep", "--period-us",
               std::to_string(kPeriodUs), "--rpdo-timeout-ms", "1000", "--config",
               dir + "/sim.json", "--canopen-eds", RIGDRIVE_EDS_DIR, external_option, shaft_iface});
  return argv;
}

// DISARMED with all three nodes booted by SDO (rigdrived's log says so); returns that status.
json wait_all_three_booted(Rigdrived& d, const std::function<std::string()>& logs) {
  const json s = d.wait_status(state_is("DISARMED"), 90000);
  EXPECT_EQ(s.value("state", ""), "DISARMED") << s.dump() << logs();
  const std::string boot_log = d.log_tail(20000);
  for (const char* n : {"drive (node 0x10): booted", "encoder (node 0x20): booted",
                        "displacement (node 0x30): booted"})
    EXPECT_NE(boot_log.find(n), std::string::npos) << n << logs();
  return s;
}

}  // namespace

TEST(Interop, RigdrivedBootsANodeCanopenDriveAndControlsTheRig) {
  const std::string iface = env_or("RIGDRIVE_VCAN", "vcan0");
  const std::string shaft_iface = env_or("RIGDRIVE_VCAN_SHAFT", "vcan1");
  const std::string node = find_node();
  const std::string interop = RIGDRIVE_INTEROP_DIR;
  ASSERT_NO_FATAL_FAILURE(expect_interop_preconditions(node, shaft_iface));

  const std::string dir = make_temp_dir("rigdrive-interop");
  ASSERT_FALSE(dir.empty());
  const std::string eds = RIGDRIVE_EDS_DIR;
  json cfg = interop_config({"pid"}, iface, dir);

  // Under TCG the guest has too little CPU for rigdrived, the simulator and node at normal
  // priority (seen: node's event loop stalled 0.3-1 s, not GC: --trace-gc showed pauses of
  // 3-70 ms; with node real-time, the simulator's encoder missed 8 SYNCs in a row) and the loop
  // faults pdo_missing. A plant and a drive's firmware are real-time: they run SCHED_FIFO 45 and
  // 40, below rigdrived's RT thread (50), via chrt when it is there.
  // Simulator -> rotor sample -> JS drive is a chain of wake-ups every period; under TCG one
  // across virtual CPUs costs milliseconds (test_sim_vcan), so those two share this test's CPU
  // (children inherit the mask). rigdrived's RT thread, which needs 12-15 ms of the 20 ms period
  // in the guest, gets another CPU (rt.cpu) when there is one: with all three on one CPU the
  // simulator's encoder missed 8 SYNCs in a row when the host was loaded. Harmless natively.
  cpu_set_t all;
  const int other = pin_to_this_cpu(all);
  // The plant above the drive (45 > 40): on the shared CPU the JS drive must not hold the
  // simulator off (seen: its encoder and displacement sensor missing 8 SYNCs in a row).
  const bool chrt = ::access("/usr/bin/chrt", X_OK) == 0;
  Child sim(sim_argv(chrt, iface, dir, "--external-drive", shaft_iface), dir + "/sim.log");
  const std::string report_path = dir + "/drive.json";
  std::vector<std::string> drive_argv = node_argv(node, chrt, 40);
  drive_argv.insert(drive_argv.end(),
                    {interop + "/drive.js", "--rig", iface, "--shaft", shaft_iface, "--eds",
                     eds + "/rig_drive.eds", "--report", report_path});
  Child drive(drive_argv, dir + "/drive.log");
  // The drive writes its first report once it is on the bus (node starts slowly under TCG).
  ASSERT_TRUE(wait_for_file(report_path, 60000, drive)) << "the JS drive did not start:\n"
                                                        << drive.log_tail(4000);
  if (other >= 0) cfg["rt"]["cpu"] = other;
  sched_setaffinity(0, sizeof all, &all);  // rigdrived's other threads go where there is room
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const auto logs = [&] {
    return "\n--- rigdrived ---\n" + d.log_tail(6000) + "\n--- sim ---\n" + sim.log_tail(3000) +
           "\n--- drive.js ---\n" + drive.log_tail(3000);
  };

  const json s = wait_all_three_booted(d, logs);
  ASSERT_EQ(s.value("state", ""), "DISARMED");
  json r = d.call("sdo_read", {{"node", "drive"}, {"index", "0x6060"}, {"sub", 0}}, 10000);
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  EXPECT_EQ(r["result"]["value"], 10) << r.dump();
  // A 1-byte write to the 2-byte heartbeat producer time: node-canopen would throw on it and
  // die; the harness answers the CiA 301 abort "data type does not match, length too low".
  r = d.call("sdo_write",
             {{"node", "drive"}, {"index", "0x1017"}, {"sub", 0}, {"type", "hex"}, {"value", "05"}},
             10000);
  EXPECT_FALSE(r.contains("result")) << r.dump();
  EXPECT_NE(r.dump().find("0x06070013"), std::string::npos) << r.dump() << logs();
  r = d.call("sdo_read", {{"node", "drive"}, {"index", "0x1017"}, {"sub", 0}}, 10000);
  ASSERT_TRUE(r.contains("result"))
      << "the drive died on the wrong-size write? " << r.dump() << logs();
  EXPECT_EQ(r["result"]["value"], 100) << r.dump();
  r = d.call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  // The torque goes through the JS drive's CiA 402 gating and scaling to the plant, the rotor
  // state comes back in its TPDOs: pid tracks the 5 rpm reference as with the simulator's drive.
  const json m = expect_pid_tracks_over_the_bus(d.sock(), 180000, logs);
  if (m.empty()) return;

  const auto rc = d.stop(30000);
  ASSERT_TRUE(rc.has_value()) << logs();
  EXPECT_EQ(*rc, 0) << logs();
  const auto drc = drive.stop(20000);
  ASSERT_TRUE(drc.has_value()) << logs();
  EXPECT_EQ(*drc, 0) << logs();
  (void)sim.stop(10000);

  // What the JS drive saw: the boot's SDO writes landed in node-canopen's dictionary.
  const json rep = read_json_file(report_path);
  ASSERT_TRUE(rep.is_object()) << report_path << logs();
  EXPECT_EQ(rep["modes_of_operation"], 10) << rep.dump();
  EXPECT_EQ(rep["interpolation_period"], json::array({2, -2})) << rep.dump();
  EXPECT_EQ(rep["heartbeat_producer_ms"], 100) << rep.dump();
  EXPECT_EQ(rep["tpdo1"], json({{"cob_id", "0x00000190"},
                                {"transmission_type", 1},
                                {"mapping", {"0x60410010", "0x60640020"}}}))
      << rep.dump();
  EXPECT_EQ(rep["tpdo2"], json({{"cob_id", "0x00000290"},
                                {"transmission_type", 1},
                                {"mapping", {"0x606C0020", "0x60770010"}}}))
      << rep.dump();
  EXPECT_EQ(rep["rpdo1"]["cob_id"], "0x00000210") << rep.dump();
  EXPECT_EQ(rep["rpdo1"]["mapping"], json::array({"0x60400010", "0x60710010"})) << rep.dump();
  EXPECT_GE(rep["boot_ups_sent"].get<int>(), 2)
      << "power-on and the boot's reset communication" << rep.dump();
  EXPECT_EQ(rep["guarded_aborts"], json::array({"0x1017sub0: 0x06070013"})) << rep.dump();
  EXPECT_EQ(rep["exceptions"], json::array()) << rep.dump();
  EXPECT_GT(rep["rpdos_enabled"].get<int>(), 150) << rep.dump();
  EXPECT_GT(rep["max_abs_torque_permille"].get<int>(), 0) << rep.dump();
  // Most TPDOs carried the rotor sample of their own SYNC, the rest the previous one (seen in the
  // pinned TCG guest: 72-98 %; the pairing by receive stamps cannot fall behind for good). The
  // speed tracking above is what judges the control; this bounds the harness's extra delay.
  EXPECT_GT(rep["syncs_with_fresh_shaft"].get<double>(), 0.5 * rep["syncs"].get<double>())
      << rep.dump();
  std::cout << "[ interop  ] rms_speed_err_alpha " << m["rms_speed_err_alpha"] << " rad/s, "
            << "running_cycles " << m["running_cycles"] << ", rpdos_enabled "
            << rep["rpdos_enabled"] << ", syncs_with_fresh_shaft " << rep["syncs_with_fresh_shaft"]
            << "/" << rep["syncs"] << ", max_rx_lag_ms " << rep["max_rx_lag_ms"]
            << ", max_event_loop_stall_ms " << rep["max_event_loop_stall_ms"] << "\n";
  const std::string sim_log = sim.log_tail(3000);
  EXPECT_NE(sim_log.find("drive external"), std::string::npos) << sim_log;
  EXPECT_EQ(sim_log.find("shaft_torque_frames 0\n"), std::string::npos) << sim_log;
  if (!HasFailure()) fs::remove_all(dir);
}

// The stator encoder 0x20 played by node-canopen as a CiA 406 encoder (tests/interop/encoder.js,
// from config/eds/cia406_encoder.eds: 0x6004 position and 0x6030 speed in 16384 units per
// revolution, 0x6001); the simulator plays the drive and the probes and publishes the stator
// angle it would measure on the shaft bus (`--external-encoder`, 0x102). rigdrived maps it with
// the cia406 preset, reads the resolution from 0x6001 at boot, and the shipped controller, which
// acts on theta, tracks the reference with that encoder's theta.
TEST(Interop, RigdrivedBootsANodeCanopenCia406EncoderAndTracksWithIt) {
  const std::string iface = env_or("RIGDRIVE_VCAN", "vcan0");
  const std::string shaft_iface = env_or("RIGDRIVE_VCAN_SHAFT", "vcan1");
  const std::string node = find_node();
  const std::string interop = RIGDRIVE_INTEROP_DIR;
  ASSERT_NO_FATAL_FAILURE(expect_interop_preconditions(node, shaft_iface));
  const ControllerChoice ctl = recommended_controller(RIGDRIVE_EXAMPLE_CONFIG);
  ASSERT_FALSE(ctl.name.empty()) << "no controller.name in " << RIGDRIVE_EXAMPLE_CONFIG;

  const std::string dir = make_temp_dir("rigdrive-interop-encoder");
  ASSERT_FALSE(dir.empty());
  const std::string eds = RIGDRIVE_EDS_DIR;
  json cfg = interop_config(ctl, iface, dir);
  cfg["bus"]["canopen"]["nodes"]["encoder"] = {
      {"eds", eds + "/cia406_encoder.eds"}, {"device_type", 0x00020196}, {"product_code", 0x4060}};
  cfg["bus"]["signals"] = {{"encoder", "cia406"}};

  cpu_set_t all;
  const int other = pin_to_this_cpu(all);
  const bool chrt = ::access("/usr/bin/chrt", X_OK) == 0;
  Child sim(sim_argv(chrt, iface, dir, "--external-encoder", shaft_iface), dir + "/sim.log");
  const std::string report_path = dir + "/encoder.json";
  std::vector<std::string> enc_argv = node_argv(node, chrt, 40);
  // The loop is in lock-step and waits for every sample: the encoder may wait as long for the
  // simulator's stator sample of this SYNC (the simulator integrates a whole period first; in the
  // guest that is more than drive.js's default 8 ms now and then).
  enc_argv.insert(enc_argv.end(),
                  {interop + "/encoder.js", "--rig", iface, "--shaft", shaft_iface, "--eds",
                   eds + "/cia406_encoder.eds", "--report", report_path, "--shaft-wait-ms", "100"});
  Child encoder(enc_argv, dir + "/encoder.log");
  ASSERT_TRUE(wait_for_file(report_path, 60000, encoder)) << "the JS encoder did not start:\n"
                                                          << encoder.log_tail(4000);
  if (other >= 0) cfg["rt"]["cpu"] = other;
  sched_setaffinity(0, sizeof all, &all);
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const auto logs = [&] {
    return "\n--- rigdrived ---\n" + d.log_tail(6000) + "\n--- sim ---\n" + sim.log_tail(3000) +
           "\n--- encoder.js ---\n" + encoder.log_tail(3000);
  };

  const json s = wait_all_three_booted(d, logs);
  ASSERT_EQ(s.value("state", ""), "DISARMED");
  // The resolution read from the encoder's own 0x6001 at boot.
  const json& units = s["canopen"]["encoder"]["device_units"];
  ASSERT_TRUE(units.contains("stator_angle")) << s["canopen"].dump();
  EXPECT_DOUBLE_EQ(units["stator_angle"]["si_per_count"].get<double>(), 2 * M_PI / 16384);
  EXPECT_DOUBLE_EQ(units["stator_rate"]["si_per_count"].get<double>(), 2 * M_PI / 16384);
  json r = d.call("sdo_read", {{"node", "encoder"}, {"index", "0x6001"}, {"sub", 0}}, 10000);
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  EXPECT_EQ(r["result"]["value"], 16384) << r.dump();
  r = d.call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump() << logs();
  const json st = d.wait_status(
      [](const json& j) {
        return j["metrics"].value("complete", false) || j.value("state", "") == "FAULT";
      },
      180000);
  ASSERT_TRUE(st.is_object() && st["metrics"].value("complete", false))
      << "the metrics window never completed: " << st.dump() << logs();
  EXPECT_EQ(st.value("state", ""), "RUNNING") << st.dump() << logs();
  const json& m = st["metrics"];
  constexpr double kRefRadS = 0.5235987755982988;  // 5 rpm
  EXPECT_LT(m["rms_speed_err_alpha"].get<double>(), 0.1 * kRefRadS) << m.dump();
  EXPECT_LT(m["rms_speed_err_theta"].get<double>(), 0.1 * kRefRadS) << m.dump();
  EXPECT_EQ(m["fault_periods"], 0) << m.dump();
  EXPECT_EQ(st["bus"].value("decode_rejected", -1), 0) << st["bus"].dump();

  const auto rc = d.stop(30000);
  ASSERT_TRUE(rc.has_value()) << logs();
  EXPECT_EQ(*rc, 0) << logs();

  // The same lock-step run with the simulator's own CiA 406 encoder on the embedded bus: both
  // encoders see the same plant at the same SYNCs and quantise it to the same 16384 units, so
  // the control is the same to rounding. A sample one period late, even now and then, is not: seen
  // with 10 of 228 SYNCs answered with the previous sample, the rms alpha-dot error was 3.5 times
  // this (docs/results/interop.md).
  const std::string ref_dir = make_temp_dir("rigdrive-interop-encoder-ref");
  json ref_cfg = cfg;
  ref_cfg["bus"]["interface"] = "sim";
  ref_cfg["bus"]["sim"] = {{"mode", "lockstep"}, {"x0", kPaperX0}, {"hold_until_enabled", true}};
  ref_cfg["loop"]["start_armed"] = true;
  ref_cfg["rt"].erase("cpu");
  ref_cfg["persistence"]["state_dir"] = ref_dir + "/state";
  ref_cfg["status"]["socket"] = ref_dir + "/rigdrive.sock";
  const DaemonRun ref = run_daemon_window(RIGDRIVED_BIN, ref_cfg, ref_dir, 180000);
  ASSERT_TRUE(ref.metrics.is_object()) << ref.log;
  for (const char* k : {"rms_speed_err_alpha", "rms_speed_err_theta", "rms_u"}) {
    const double a = ref.metrics[k].get<double>();
    EXPECT_NEAR(m[k].get<double>(), a, 1e-6 * a)
        << k << ": node-canopen's encoder " << m[k] << ", the simulator's " << a;
  }
  if (!HasFailure()) fs::remove_all(ref_dir);
  const auto erc = encoder.stop(20000);
  ASSERT_TRUE(erc.has_value()) << logs();
  EXPECT_EQ(*erc, 0) << logs();
  (void)sim.stop(10000);

  // What the JS encoder saw: the boot's TPDO1 mapping of the cia406 preset, in its dictionary.
  const json rep = read_json_file(report_path);
  ASSERT_TRUE(rep.is_object()) << report_path << logs();
  EXPECT_EQ(rep["tpdo1"], json({{"cob_id", "0x000001A0"},
                                {"transmission_type", 1},
                                {"mapping", {"0x60040020", "0x60300110"}}}))
      << rep.dump();
  EXPECT_EQ(rep["resolution"], 16384) << rep.dump();
  EXPECT_EQ(rep["heartbeat_producer_ms"], 100) << rep.dump();
  EXPECT_GE(rep["boot_ups_sent"].get<int>(), 2) << rep.dump();
  EXPECT_EQ(rep["exceptions"], json::array()) << rep.dump();
  EXPECT_EQ(rep["speed_clamps"], 0) << rep.dump();
  EXPECT_GT(rep["syncs_with_fresh_stator"].get<double>(), 0.5 * rep["syncs"].get<double>())
      << rep.dump();
  std::cout << "[ interop  ] CiA 406 encoder: " << ctl.name << " rms_speed_err_alpha "
            << m["rms_speed_err_alpha"] << " rad/s, rms_speed_err_theta "
            << m["rms_speed_err_theta"] << " rad/s, syncs_with_fresh_stator "
            << rep["syncs_with_fresh_stator"] << "/" << rep["syncs"] << ", max_rx_lag_ms "
            << rep["max_rx_lag_ms"] << "; the simulator's own encoder: rms_speed_err_alpha "
            << ref.metrics["rms_speed_err_alpha"] << "\n";
  const std::string sim_log = sim.log_tail(3000);
  EXPECT_NE(sim_log.find("encoder external"), std::string::npos) << sim_log;
  if (!HasFailure()) fs::remove_all(dir);
}
