// rigdrived --bus sim with bus.canopen.boot: the embedded simulator's nodes are CANopen slaves
// with vendor defaults (config/eds/), the daemon boots them by SDO while its loop waits in
// WAIT_NODES and then runs: DISARMED, arm, RUNNING with the sensors flowing. A wrong identity fails
// that node's boot: the daemon stays up in WAIT_NODES (no torque, never RUNNING even armed), status
// "canopen" names the node and the object. A bad EDS is refused
// by --check-config with exit 2, naming file, line and object. `rigdrive sdo` reads and writes the
// booted slaves' objects through the daemon while it is DISARMED and is refused while RUNNING.
#include <gtest/gtest.h>

#include "bus_run.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace rigdrive::test;

namespace {

json canopen_config(const std::string& dir) {
  json cfg = daemon_config({"pid"}, 2000, "sim", dir, kPaperX0);
  cfg["loop"]["start_armed"] = false;
  cfg["bus"]["canopen"] = canopen_bus(RIGDRIVE_EDS_DIR, 500);
  return cfg;
}

// The `rigdrive` CLI once: exit code and what it printed (stdout and stderr).
std::pair<int, std::string> rigdrive_cli(const std::string& dir, std::vector<std::string> args) {
  static int n = 0;
  args.insert(args.begin(), RIGDRIVE_CLI_BIN);
  Child c(args, dir + "/cli-" + std::to_string(++n) + ".log");
  const auto rc = c.wait_for(20000);
  return {rc.value_or(-1), c.log_tail()};
}

// dir/drive.eds: the shipped drive EDS with 0x6076 rated torque rated_mnm (the shipped one: 10).
bool write_drive_eds_rated(const std::string& dir, int rated_mnm) {
  std::ifstream in(std::string(RIGDRIVE_EDS_DIR) + "/rig_drive.eds");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  const std::string from = "AccessType=ro\nDefaultValue=10\n";
  const auto at = text.find(from, text.find("[6076]"));
  if (at == std::string::npos) return false;
  text.replace(at, from.size(), "AccessType=ro\nDefaultValue=" + std::to_string(rated_mnm) + "\n");
  std::ofstream(dir + "/drive.eds") << text;
  return true;
}

}  // namespace

TEST(CanopenSim, BootsTheSlavesBySdoThenRuns) {
  const std::string dir = make_temp_dir("rigdrive-canopen-e2e");
  ASSERT_FALSE(dir.empty());
  Rigdrived d(RIGDRIVED_BIN, dir, canopen_config(dir));
  const std::string& sock = d.sock();
  json s = d.wait_status(state_is("DISARMED"), 30000);
  ASSERT_EQ(s.value("state", ""), "DISARMED") << s.dump() << d.log_tail();
  // Commissioning while DISARMED: what the boot wrote, a write and its read-back, an abort.
  auto [rc_read, out_read] =
      rigdrive_cli(dir, {"--socket", sock, "sdo", "read", "drive", "0x6060", "0"});
  EXPECT_EQ(rc_read, 0) << out_read;
  EXPECT_NE(out_read.find("drive (node 0x10) 0x6060sub0 (Modes of operation) = 10 [INTEGER8: 0A]"),
            std::string::npos)
      << out_read;
  auto [rc_write, out_write] =
      rigdrive_cli(dir, {"--socket", sock, "sdo", "write", "encoder", "0x1017", "0", "150"});
  EXPECT_EQ(rc_write, 0) << out_write;
  auto [rc_back, out_back] =
      rigdrive_cli(dir, {"--socket", sock, "sdo", "read", "32", "0x1017", "0"});
  EXPECT_NE(out_back.find("= 150 [UNSIGNED16: 96 00]"), std::string::npos) << out_back;
  auto [rc_abort, out_abort] =
      rigdrive_cli(dir, {"--socket", sock, "sdo", "read", "drive", "0x2FFF", "0"});
  EXPECT_EQ(rc_abort, 3) << out_abort;
  EXPECT_NE(out_abort.find("0x06020000 (object does not exist in the object dictionary)"),
            std::string::npos)
      << out_abort;
  const json r = d.call("arm");
  ASSERT_TRUE(r.contains("result")) << r.dump();
  s = d.wait_status(state_is("RUNNING"), 15000);
  ASSERT_EQ(s.value("state", ""), "RUNNING") << s.dump() << d.log_tail();
  auto [rc_run, out_run] =
      rigdrive_cli(dir, {"--socket", sock, "sdo", "read", "drive", "0x6060", "0"});
  EXPECT_EQ(rc_run, 3) << out_run;
  EXPECT_NE(out_run.find("sdo_read refused while RUNNING"), std::string::npos) << out_run;
  EXPECT_EQ(d.wait_status([](const json&) { return true; }, 5000).value("state", ""), "RUNNING");
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  // The boot was logged node by node (before the sdo commands' lines).
  const std::string log = d.log_tail(50000);
  EXPECT_NE(log.find("CANopen drive (node 0x10): booted"), std::string::npos) << log;
  fs::remove_all(dir);
}

TEST(CanopenSim, TheTorqueUnitFollowsTheDrive) {
  // A drive whose rated torque 0x6076 is 20 mN m: the boot reads it and the loop runs with it.
  const std::string dir = make_temp_dir("rigdrive-canopen-torque");
  ASSERT_FALSE(dir.empty());
  ASSERT_TRUE(write_drive_eds_rated(dir, 20));
  json cfg = canopen_config(dir);
  cfg["bus"]["canopen"]["nodes"]["drive"]["eds"] = "drive.eds";
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const json s = d.wait_status(state_is("DISARMED"), 30000);
  ASSERT_EQ(s.value("state", ""), "DISARMED") << s.dump() << d.log_tail();
  EXPECT_NE(d.log_tail().find("drive torque unit: 0x6076 = 20 mN m, 0x6072 = 10000 per mille"),
            std::string::npos)
      << d.log_tail();
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  fs::remove_all(dir);
}

// A rig whose torque limit is beyond the lab drive's fixed layout (heavy-lab: 1 N m, the fixed
// RPDO scaling carries 0.1 N m): with the CANopen boot the unit is the drive's own (0x6076 x
// 0x6072, here a simulated drive rated 0.1 N m x 10000 per mille = 1 N m), so the config is
// accepted, the loop runs and commands torque beyond the lab drive's whole range. Without the
// boot the same rig is refused by --check-config, naming the key.
TEST(CanopenSim, AHeavyRigRunsOnADriveRatedForIt) {
  const std::string dir = make_temp_dir("rigdrive-canopen-heavy");
  ASSERT_FALSE(dir.empty());
  const std::string heavy = std::string(RIGDRIVE_EDS_DIR) + "/../rigs/heavy-lab.json";
  json fixed = daemon_config({"pid"}, 2000, "sim", dir, kPaperX0);
  fixed["rig"] = heavy;
  std::ofstream(dir + "/fixed.json") << fixed.dump(2);
  {
    Child c({RIGDRIVED_BIN, "--check-config", dir + "/fixed.json"}, dir + "/check-fixed.log");
    const auto rc = c.wait_for(20000);
    ASSERT_TRUE(rc.has_value());
    EXPECT_EQ(*rc, 2) << c.log_tail();
    EXPECT_NE(c.log_tail().find("rig.torque_limit_nm"), std::string::npos) << c.log_tail();
    EXPECT_NE(c.log_tail().find("exceeds the largest torque the drive RPDO can carry"),
              std::string::npos)
        << c.log_tail();
  }

  json cfg = canopen_config(dir);
  cfg["rig"] = heavy;
  cfg["loop"]["start_armed"] = true;
  cfg["bus"]["sim"]["drive_rated_torque_nm"] = 0.1;
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const json s = d.wait_status(
      [](const json& j) {
        return j.value("state", "") == "RUNNING" && j.contains("metrics") &&
               j["metrics"].value("running_s", 0.0) >= 2.0;
      },
      40000);
  ASSERT_EQ(s.value("state", ""), "RUNNING") << s.dump() << d.log_tail();
  EXPECT_GT(s["metrics"]["max_abs_u"].get<double>(), 0.1) << s["metrics"].dump();
  EXPECT_LE(s["metrics"]["max_abs_u"].get<double>(), 1.0 + 1e-9) << s["metrics"].dump();
  EXPECT_NE(d.log_tail().find("0x6076 = 100 mN m"), std::string::npos) << d.log_tail();
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  fs::remove_all(dir);
}

// The field string (lateral: false, 40 kN m, T = 20 ms) through the daemon over the embedded
// simulator, its nodes booted by SDO: no displacement node anywhere (none booted, emulated,
// awaited or supervised), the status shows no rho (null lateral entries, no rho metrics, no
// displacement node), and the loop runs the shipped controller at the field's period on a drive
// rated for it (0x6076 4 kN m x 0x6072 10000 per mille). A displacement EDS named for such a rig
// is refused by --check-config, naming the key.
TEST(CanopenSim, AFieldStringRunsWithNoDisplacementNode) {
  const std::string dir = make_temp_dir("rigdrive-canopen-field");
  ASSERT_FALSE(dir.empty());
  const std::string field = std::string(RIGDRIVE_EDS_DIR) + "/../rigs/field-3km.json";
  json cfg = daemon_config(
      {"afhinf-nominal",
       {{"design", "sampled"}, {"delay_periods", 0.5}, {"theta_bound", "projection"}}},
      20000, "sim", dir, {0, 0, 0, 0, 0, 0, 0, 0});
  cfg["rig"] = field;
  cfg["bus"]["canopen"] = canopen_bus(RIGDRIVE_EDS_DIR, 500);
  cfg["bus"]["sim"]["drive_rated_torque_nm"] = 4000.0;
  cfg["metrics"] = {{"settle_s", 2.0}, {"window_s", 0.0}};

  json with_probes = cfg;
  std::ofstream(dir + "/probes.json") << with_probes.dump(2);
  {
    Child c({RIGDRIVED_BIN, "--check-config", dir + "/probes.json"}, dir + "/check-probes.log");
    const auto rc = c.wait_for(20000);
    ASSERT_TRUE(rc.has_value());
    EXPECT_EQ(*rc, 2) << c.log_tail();
    EXPECT_NE(c.log_tail().find("bus.canopen.nodes.displacement.eds"), std::string::npos)
        << c.log_tail();
    EXPECT_NE(c.log_tail().find("the rig has no displacement node"), std::string::npos)
        << c.log_tail();
  }

  cfg["bus"]["canopen"]["nodes"].erase("displacement");
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const json s = d.wait_status(
      [](const json& j) {
        return j.value("state", "") == "RUNNING" && j.contains("metrics") &&
               j["metrics"].value("running_s", 0.0) >= 3.0;
      },
      60000);
  ASSERT_EQ(s.value("state", ""), "RUNNING") << s.dump() << d.log_tail();
  EXPECT_FALSE(s["nodes"].contains("displacement")) << s["nodes"].dump();
  EXPECT_TRUE(s["nodes"].contains("drive") && s["nodes"].contains("encoder"));
  EXPECT_FALSE(s["canopen"].contains("displacement")) << s["canopen"].dump();
  EXPECT_TRUE(s["canopen"]["drive"]["booted"].get<bool>()) << s["canopen"].dump();
  EXPECT_TRUE(s["canopen"]["encoder"]["booted"].get<bool>()) << s["canopen"].dump();
  for (const char* v : {"x", "x_r", "e"}) {
    for (const int i : {0, 2, 4, 6}) EXPECT_TRUE(s[v][i].is_null()) << v << " " << s[v].dump();
    for (const int i : {1, 3, 5, 7}) EXPECT_TRUE(s[v][i].is_number()) << v << " " << s[v].dump();
  }
  for (const char* k : {"rms_rho_m", "rms_radial_dev_m", "max_rho_m"})
    EXPECT_FALSE(s["metrics"].contains(k)) << k;
  EXPECT_FALSE(s["estimator"].contains("displacement_missing"));
  // The string turns: the drive's speed moves towards the field's 100 rpm reference with a
  // torque beyond anything the lab drive could take.
  EXPECT_GT(s["x"][7].get<double>(), 0.0) << s["x"].dump();
  EXPECT_GT(s["metrics"]["max_abs_u"].get<double>(), 1000.0) << s["metrics"].dump();
  EXPECT_EQ(s["metrics"]["fault_periods"].get<int>(), 0) << s["metrics"].dump();
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  EXPECT_EQ(d.log_tail().find("rho="), std::string::npos) << d.log_tail();
  fs::remove_all(dir);
}

// A torque limit beyond what the booted drive takes (a drive rated 5 mN m: 0x6076 x 0x6072 =
// 0.05 N m, the configured limit 0.1 N m): the drive's boot is refused by name, the daemon stays
// up without torque.
TEST(CanopenSim, ATorqueLimitBeyondTheDrivesFailsItsBootByName) {
  const std::string dir = make_temp_dir("rigdrive-canopen-limit");
  ASSERT_FALSE(dir.empty());
  ASSERT_TRUE(write_drive_eds_rated(dir, 5));
  json cfg = canopen_config(dir);
  cfg["bus"]["canopen"]["nodes"]["drive"]["eds"] = "drive.eds";
  cfg["rig"] = {{"torque_limit_nm", 0.1}};
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  const json s = d.wait_status(
      [](const json& j) {
        return j.contains("canopen") && j["canopen"]["drive"]["failures"].get<int>() >= 1;
      },
      30000);
  ASSERT_TRUE(s.contains("canopen")) << s.dump() << d.log_tail();
  const json& drv = s["canopen"]["drive"];
  EXPECT_FALSE(drv["booted"].get<bool>()) << drv.dump();
  EXPECT_NE(drv["message"].get<std::string>().find(
                "drive (node 0x10): rig torque_limit_nm 0.100000 N m exceeds what the drive "
                "takes (0x6076 5 mN m x 0x6072 10000 per mille = 0.050000 N m)"),
            std::string::npos)
      << drv.dump();
  EXPECT_EQ(s.value("state", ""), "WAIT_NODES") << s.dump();
  EXPECT_EQ(s.value("u_nm", 1.0), 0.0);
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  fs::remove_all(dir);
}

TEST(CanopenSim, AWrongIdentityKeepsTheDaemonUpWithoutTorqueAndNamesNodeAndObject) {
  const std::string dir = make_temp_dir("rigdrive-canopen-id");
  ASSERT_FALSE(dir.empty());
  json cfg = canopen_config(dir);
  cfg["loop"]["start_armed"] = true;  // armed: still never RUNNING while a node is not booted
  cfg["bus"]["canopen"]["nodes"]["encoder"]["product_code"] = 0x999;
  Rigdrived d(RIGDRIVED_BIN, dir, cfg);
  // The socket answers from the start, while the boot service boots the nodes: the status shows
  // each node's boot as it goes (booting, then booted or failed).
  bool seen_before_done = false;
  const json s = d.wait_status(
      [&](const json& j) {
        if (!j.contains("canopen") || !j["canopen"].is_object()) return false;
        const json& c = j["canopen"];
        const bool done = c["encoder"]["failures"].get<int>() >= 1 &&
                          c["drive"]["boots"].get<int>() >= 1 &&
                          c["displacement"]["boots"].get<int>() >= 1;
        if (!done) seen_before_done = true;
        return done;
      },
      30000);
  ASSERT_TRUE(s.is_object() && s.contains("canopen")) << s.dump() << d.log_tail();
  EXPECT_TRUE(seen_before_done) << "the status was not served before the boot ended";
  const json& enc = s["canopen"]["encoder"];
  EXPECT_FALSE(enc["booted"].get<bool>()) << enc.dump();
  EXPECT_EQ(enc["object"], "0x1018sub2") << enc.dump();
  EXPECT_NE(enc["message"].get<std::string>().find(
                "encoder (node 0x20): 0x1018sub2 (product code): expected 0x00000999"),
            std::string::npos)
      << enc.dump();
  EXPECT_TRUE(s["canopen"]["drive"]["booted"].get<bool>());
  // A second later: still up, still WAIT_NODES, no torque.
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const json later = d.status();
  ASSERT_TRUE(later.is_object()) << d.log_tail();
  EXPECT_EQ(later.value("state", ""), "WAIT_NODES") << later.dump();
  EXPECT_EQ(later.value("u_nm", 1.0), 0.0) << later.dump();
  const auto rc = d.stop(20000);
  ASSERT_TRUE(rc.has_value()) << d.log_tail();
  EXPECT_EQ(*rc, 0) << d.log_tail();
  const std::string log = d.log_tail(50000);
  EXPECT_NE(log.find("CANopen boot failed: encoder (node 0x20): 0x1018sub2 (product code)"),
            std::string::npos)
      << log;
  EXPECT_EQ(log.find("-> RUNNING"), std::string::npos) << log;
  fs::remove_all(dir);
}

TEST(CanopenSim, CheckConfigNamesFileLineAndObjectOfABadEds) {
  const std::string dir = make_temp_dir("rigdrive-canopen-eds");
  ASSERT_FALSE(dir.empty());
  // A copy of the drive's EDS with a broken DataType, next to the config (relative path).
  std::ifstream in(std::string(RIGDRIVE_EDS_DIR) + "/rig_drive.eds");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  const std::string from =
      "[6076]\nParameterName=Motor rated torque\nObjectType=0x7\nDataType=0x0007";
  const auto at = text.find(from);
  ASSERT_NE(at, std::string::npos);
  const int line =
      1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(at), '\n')) +
      3;
  text.replace(at, from.size(),
               "[6076]\nParameterName=Motor rated torque\nObjectType=0x7\nDataType=oops");
  fs::create_directories(dir + "/eds");
  std::ofstream(dir + "/eds/drive.eds") << text;
  json cfg = canopen_config(dir);
  cfg["bus"]["canopen"]["nodes"]["drive"]["eds"] = "eds/drive.eds";
  std::ofstream(dir + "/rigdrive.json") << cfg.dump(2);
  Child d({RIGDRIVED_BIN, "--check-config", dir + "/rigdrive.json"}, dir + "/check.log");
  const auto rc = d.wait_for(30000);
  ASSERT_TRUE(rc.has_value());
  EXPECT_EQ(*rc, 2);
  const std::string log = d.log_tail();
  const std::string want = "bus.canopen.nodes.drive.eds: " + dir +
                           "/eds/drive.eds:" + std::to_string(line) + ": object 0x6076: DataType";
  EXPECT_NE(log.find(want), std::string::npos) << want << "\n" << log;
  fs::remove_all(dir);
}

// Devices as they come (issue 23): the stator encoder a CiA 406 one of 16384 units per turn
// (0x6001) with position 0x6004 and speed 0x6030, the probes a CiA 404 measuring device in um
// (0x6131/0x6132), on one node or, as config/rigdrive-cia406.json maps them, two. The boot maps
// those objects, reads their units into status, and the loop tracks with them as with the rigdrive
// layout: the same lock-step run, where only the sensors' resolution differs, lands within 10 % of
// it.
TEST(CanopenSim, ACia406EncoderAndCia404ProbesAreBootedReadAndTracked) {
  const auto run = [](bool cia406, bool pair) {
    const std::string dir = make_temp_dir("rigdrive-canopen-cia406");
    // The shipped controller at the shipped period: it uses the bit end's theta and theta-dot.
    json cfg =
        daemon_config(recommended_controller(RIGDRIVE_EXAMPLE_CONFIG), 1000, "sim", dir, kPaperX0);
    cfg["bus"]["canopen"] = canopen_bus(RIGDRIVE_EDS_DIR, 500);
    cfg["loop"]["lockstep"] = true;
    if (cia406) {
      auto& n = cfg["bus"]["canopen"]["nodes"];
      n["encoder"] = {{"eds", std::string(RIGDRIVE_EDS_DIR) + "/cia406_encoder.eds"},
                      {"device_type", 0x00020196},
                      {"product_code", 0x4060}};
      n["displacement"] = {{"eds", std::string(RIGDRIVE_EDS_DIR) + "/cia404_probes.eds"},
                           {"device_type", 0x00020194},
                           {"product_code", 0x4040}};
      cfg["bus"]["signals"] = {{"encoder", "cia406"}, {"displacement", "cia404"}};
    }
    if (pair) {  // the probes as two CiA 404 nodes, one channel each (displacement_y 0x31)
      cfg["bus"]["canopen"]["nodes"]["displacement_y"] =
          cfg["bus"]["canopen"]["nodes"]["displacement"];
      cfg["bus"]["signals"]["displacement"] = "cia404-pair";
    }
    DaemonRun r = run_daemon_window(RIGDRIVED_BIN, cfg, dir, 120000);
    fs::remove_all(dir);
    return r;
  };
  const DaemonRun ref = run(false, false);
  const DaemonRun dev = run(true, false);
  const DaemonRun two = run(true, true);
  ASSERT_TRUE(dev.last_status.is_object()) << dev.log;
  ASSERT_TRUE(ref.last_status.is_object()) << ref.log;
  const json& units = dev.last_status["canopen"]["encoder"]["device_units"];
  ASSERT_TRUE(units.contains("stator_angle")) << dev.last_status["canopen"].dump();
  EXPECT_DOUBLE_EQ(units["stator_angle"]["si_per_count"].get<double>(), 2 * M_PI / 16384);
  EXPECT_DOUBLE_EQ(units["stator_rate"]["si_per_count"].get<double>(), 2 * M_PI / 16384);
  const json& probe = dev.last_status["canopen"]["displacement"]["device_units"];
  ASSERT_TRUE(probe.contains("rotor_y")) << dev.last_status["canopen"].dump();
  EXPECT_NEAR(probe["rotor_y"]["si_per_count"].get<double>(), 1e-6, 1e-18);
  EXPECT_EQ(dev.last_status["bus"].value("decode_rejected", -1), 0)
      << dev.last_status["bus"].dump();
  // The identity: what the config gives, the rest from the EDS, each saying where it came from.
  const json& id = dev.last_status["canopen"]["encoder"]["identity"];
  EXPECT_EQ(id["product_code"].value("from", ""), "config") << id.dump();
  EXPECT_EQ(id["vendor_id"].value("from", ""), "EDS") << id.dump();
  EXPECT_EQ(id["vendor_id"].value("expected", ""), "0x00000E5D") << id.dump();
  EXPECT_EQ(dev.exit_code, 0) << dev.log;
  ASSERT_TRUE(dev.metrics.is_object() && ref.metrics.is_object()) << dev.log;
  const double e_ref = ref.metrics["rms_speed_err_alpha"].get<double>();
  const double e_dev = dev.metrics["rms_speed_err_alpha"].get<double>();
  std::printf(
      "[ figures  ] rms alpha-dot error: rigdrive layout %.5f, CiA 406 + 404 %.5f rad/s; "
      "theta-dot %.5f, %.5f; rho %.3g, %.3g m\n",
      e_ref, e_dev, ref.metrics["rms_speed_err_theta"].get<double>(),
      dev.metrics["rms_speed_err_theta"].get<double>(), ref.metrics["rms_rho_m"].get<double>(),
      dev.metrics["rms_rho_m"].get<double>());
  EXPECT_GT(e_ref, 0.0);
  EXPECT_LE(std::abs(e_dev - e_ref), 0.10 * e_ref) << "CiA 406 " << e_dev << " vs " << e_ref;

  // The probes as two nodes: each booted, each one channel's unit read, x and y from their own
  // TPDOs, and the same control as with one probe node (the same quantities, the same units).
  ASSERT_TRUE(two.last_status.is_object()) << two.log;
  const json& co = two.last_status["canopen"];
  ASSERT_TRUE(co.contains("displacement_y")) << co.dump();
  EXPECT_TRUE(co["displacement_y"].value("booted", false)) << co.dump();
  EXPECT_NEAR(co["displacement_y"]["device_units"]["rotor_y"]["si_per_count"].get<double>(), 1e-6,
              1e-18);
  EXPECT_FALSE(co["displacement"]["device_units"].contains("rotor_y")) << co.dump();
  EXPECT_NE(two.log.find("displacement_y (node 0x31): booted"), std::string::npos) << two.log;
  EXPECT_EQ(two.last_status["bus"].value("decode_rejected", -1), 0);
  EXPECT_EQ(two.exit_code, 0) << two.log;
  ASSERT_TRUE(two.metrics.is_object()) << two.log;
  const double e_two = two.metrics["rms_speed_err_alpha"].get<double>();
  std::printf(
      "[ figures  ] probes as two CiA 404 nodes: rms alpha-dot error %.5f rad/s, rho %.3g m\n",
      e_two, two.metrics["rms_rho_m"].get<double>());
  EXPECT_NEAR(e_two, e_dev, 1e-3 * e_dev) << "one probe node " << e_dev << ", two " << e_two;
  EXPECT_NEAR(two.metrics["rms_rho_m"].get<double>(), dev.metrics["rms_rho_m"].get<double>(),
              1e-3 * dev.metrics["rms_rho_m"].get<double>());
}
