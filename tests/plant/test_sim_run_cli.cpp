// `rigdrive-sim run` bad input: every mistake gives exit code 2 and a message naming it.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "builtin_eds.hpp"
#include "commands.hpp"
#include "run_config.hpp"

namespace rigdrive::plant::app {
namespace {

struct Result {
  int rc;
  std::string err;
};

Result run(std::vector<std::string> args) {
  std::ostringstream out, err;
  const int rc = run_command(Args(args), out, err);
  return {rc, err.str()};
}

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}

TEST(SimRunCli, BadArgumentsExitTwoNamingTheProblem) {
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{}, "no CAN interface"},
      {{"--bus"}, "--bus needs a value"},
      {{"--bus", "vcan0", "--frobnicate"}, "unknown argument '--frobnicate'"},
      {{"--bus", "vcan0", "--period-us", "abc"}, "--period-us: not an integer"},
      {{"--bus", "vcan0", "--period-us", "10"}, "outside 50..1000000"},
      {{"--bus", "vcan0", "--duration", "-1"}, "--duration: must be > 0"},
      {{"--bus", "vcan0", "--fault", "1:explode"}, "unknown fault command 'explode'"},
      {{"--bus", "vcan0", "--set", "mu=-1"}, "--set"},
      {{"--bus", "vcan0", "--lockstep=yes"}, "takes no value"},
      {{"--bus", "averyveryverylongname"}, "longer than 15 characters"},
      {{"--bus", "vcan0", "--config", "/nonexistent/sim.json"},
       "cannot read '/nonexistent/sim.json'"},
      {{"--bus", "nosuchcan3"}, "nosuchcan3"},
      {{"--bus", "vcan0", "--canopen-eds", "/nonexistent"},
       "--canopen-eds: /nonexistent/rig_drive.eds: cannot read"},
      {{"--bus", "vcan0", "--fixed-layout", "--drive-rated-torque-nm", "5"},
       "--drive-rated-torque-nm and --fixed-layout: the fixed layout's drive has no 0x6076"},
      {{"--bus", "vcan0", "--fixed-layout", "--canopen-eds", "config/eds"},
       "--canopen-eds and --fixed-layout: give one"},
      {{"--bus", "vcan0", "--devices", "x.json", "--fixed-layout"},
       "--devices and --fixed-layout: give one"},
      {{"--bus", "vcan0", "--external-drive", "vcan1", "--external-encoder", "vcan2"},
       "--external-encoder vcan2: the shaft bus is already vcan1 (--external-drive)"},
      {{"--bus", "vcan0", "--external-encoder", "vcan0"},
       "--external-encoder vcan0: the motor shaft needs a bus of its own"},
      {{"--bus", "vcan0", "--drive-rated-torque-nm", "0"}, "is outside 0.001..4.29e6 N m"},
      {{"--bus", "vcan0", "--drive-rated-torque-nm", "x"}, "not a finite number: 'x'"},
      {{"--bus", "vcan0", "--set-at", "x:bit_wob_n=1"}, "--set-at: time of 'x:bit_wob_n=1'"},
      {{"--bus", "vcan0", "--set-at", "1:warp=9"}, "--set-at: unknown parameter 'warp'"},
      {{"--bus", "vcan0", "--scenario"}, "--scenario needs a value"},
      {{"--bus", "vcan0", "--scenario", "/nonexistent/s.json"},
       "--scenario: cannot read '/nonexistent/s.json'"},
      {{"--bus", "vcan0", "--external-drive", "vcan0"}, "needs a bus of its own"},
      {{"--bus", "vcan0", "--external-drive"}, "--external-drive needs a value"},
  };
  for (const auto& [args, expect] : cases) {
    const Result r = run(args);
    EXPECT_EQ(r.rc, 2) << expect;
    EXPECT_NE(r.err.find(expect), std::string::npos) << "wanted '" << expect << "' in: " << r.err;
  }
}

// The simulator's config is read by rigdrived's strict section reader (common::JsonSection):
// the same words for the same mistakes.
TEST(SimRunCli, BadConfigFilesNameTheKey) {
  const std::pair<std::string, std::string> cases[] = {
      {"{", "not valid JSON"},
      {"[]", "top level must be an object"},
      {R"({"speed": 3})", "speed: unknown key"},
      {R"({"bus": {"drive_node": 200}})", "bus.drive_node: out of range: 200 (allowed 1..127)"},
      {R"({"bus": {"drive_nod": 16}})", "bus.drive_nod: unknown key"},
      {R"({"bus": 5})", "bus: must be an object"},
      {R"({"bus": {"drive_node": 32}})", "distinct"},
      {R"({"bus": {"interface": 5}})", "bus.interface: must be a string"},
      {R"({"sensors": {"encoder_counts_per_rev": 1000}})", "power of two"},
      {R"({"sensors": {"displacement_noise_m": "lots"}})", "sensors.displacement_noise_m"},
      {R"({"plant": {"x0": [1, 2]}})", "plant.x0: expected 8 numbers"},
      {R"({"plant": {"params": {"warp": 9}}})", "warp"},
      {R"({"faults": ["zz"]})", "expected T:COMMAND"},
      {R"({"period_us": 1.5})", "period_us: must be an integer"},
      // No exception escapes the loader, duplicates are refused by name.
      {R"({"period_us": 1e400})", "period_us: number out of range"},
      {R"({"plant": {"x0": [0.02, 0, 0, 0, 0, 0, 0, 1e999]}})", "plant.x0[7]: number out of range"},
      {R"({"period_us": 18446744073709551615})", "period_us: out of range: 18446744073709551615"},
      {R"({"seed": 1, "seed": 2})", "seed: duplicate key"},
      {R"({"bus": {"drive_node": 16, "drive_node": 17}})", "bus.drive_node: duplicate key"},
      {"\xff", "not valid JSON"},
  };
  int i = 0;
  for (const auto& [text, expect] : cases) {
    const std::string path = write_temp("sim_cfg_" + std::to_string(i++) + ".json", text);
    const Result r = run({"--bus", "vcan0", "--config", path});
    EXPECT_EQ(r.rc, 2) << text;
    EXPECT_NE(r.err.find(expect), std::string::npos) << "wanted '" << expect << "' in: " << r.err;
  }
}

TEST(SimRunCli, ConfigThenCommandLineOverrides) {
  const std::string path = write_temp("sim_ok.json", R"({
    "bus": {"interface": "can7", "drive_node": 17},
    "period_us": 2000, "heartbeat_ms": 50,
    "sensors": {"encoder_counts_per_rev": 4096, "delay_periods": 2},
    "plant": {"params": {"mu": 0.2}, "disturbance_nm": 0.001},
    "faults": ["0.5:freeze encoder"]})");
  RunConfig c;
  const std::vector<std::string> args = {"--config", path, "--bus", "vcan1", "--period-us", "500"};
  ASSERT_FALSE(parse_run_args(Args(args), c).has_value());
  EXPECT_EQ(c.interface, "vcan1");
  EXPECT_EQ(c.period_ns, 500'000);
  EXPECT_EQ(c.nodes.ids.drive, 17);
  EXPECT_EQ(c.nodes.heartbeat_period_ns, 50'000'000);
  EXPECT_EQ(c.nodes.sensors.encoder_counts_per_rev, 4096);
  EXPECT_EQ(c.nodes.sensors.delay_periods, 2);
  EXPECT_DOUBLE_EQ(c.params.mu, 0.2);
  EXPECT_DOUBLE_EQ(c.initial_disturbance_nm, 0.001);
  ASSERT_EQ(c.faults.size(), 1u);
  EXPECT_DOUBLE_EQ(c.faults[0].at_s, 0.5);
}

// --scenario: the plant side of the shipped stick-slip file (params, x0, set_at, duration,
// dt_control_s as the lock-step period); the command line still overrides it.
TEST(SimRunCli, ScenarioGivesThePlantSideAndTheCommandLineWins) {
  const std::string file = std::string(RIGDRIVE_SCENARIO_DIR) + "/stick-slip.json";
  RunConfig c;
  const std::vector<std::string> args = {"--bus", "vcan0", "--scenario",
                                         file,    "--set", "bit_mu_coulomb=0.4"};
  ASSERT_FALSE(parse_run_args(Args(args), c).has_value());
  EXPECT_DOUBLE_EQ(c.params.K_tor_nm_per_rad, 1.0);
  EXPECT_DOUBLE_EQ(c.params.bit_wob_n, 5.0);
  EXPECT_DOUBLE_EQ(c.params.bit_mu_coulomb, 0.4);  // the command line over the file's 0.5
  EXPECT_EQ(c.period_ns, 1'000'000);
  EXPECT_DOUBLE_EQ(c.duration_s, 20.0);
  ASSERT_EQ(c.param_changes.size(), 1u);
  EXPECT_DOUBLE_EQ(c.param_changes[0].t_s, 10.0);
  EXPECT_EQ(c.param_changes[0].name, "bit_wob_n");
  EXPECT_DOUBLE_EQ(c.param_changes[0].value, 6.5);

  const std::string bad = write_temp("scenario_bad_period.json", R"({"dt_control_s": 5})");
  const Result r = run({"--bus", "vcan0", "--scenario", bad});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find("dt_control_s: the lock-step period must be 50 us .. 1 s"),
            std::string::npos)
      << r.err;
}

// The control socket shares the status socket's policy for its path (common::UnixListener): a
// stale socket file is replaced, a live one is not taken over, a regular file is left alone.
TEST(SimControlSocket, StaleReplacedLiveRefusedFileKept) {
  const std::string path = testing::TempDir() + "sim-control.sock";
  std::remove(path.c_str());
  {
    ControlSocket first;
    ASSERT_FALSE(first.open(path).has_value());
    ControlSocket second;
    const auto err = second.open(path);
    ASSERT_TRUE(err.has_value());
    EXPECT_NE(err->find("another process is listening"), std::string::npos) << *err;
    EXPECT_TRUE(std::filesystem::exists(path)) << "the live socket stays";
  }
  EXPECT_FALSE(std::filesystem::exists(path)) << "the socket file goes with its listener";

  // A stale socket file: bound, then closed without removing it (as by a crashed process).
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ::close(fd);
  {
    ControlSocket after_crash;
    EXPECT_FALSE(after_crash.open(path).has_value());
  }

  std::ofstream(path) << "precious";
  ControlSocket on_file;
  const auto err = on_file.open(path);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find(path), std::string::npos) << *err;
  EXPECT_TRUE(std::filesystem::is_regular_file(path));
  std::remove(path.c_str());
}

TEST(SimRunCli, BadEdsNamesFileLineAndObject) {
  const std::string dir = testing::TempDir() + "canopen-eds-bad";
  std::filesystem::create_directories(dir);
  for (const char* n : {"drive", "encoder", "displacement"}) {
    std::ifstream in(std::string(RIGDRIVE_EDS_DIR) + "/rig_" + n + ".eds");
    std::stringstream ss;
    ss << in.rdbuf();
    std::string text = ss.str();
    if (std::string(n) == "encoder") {
      const auto at = text.find("AccessType=ro\nDefaultValue=0\nPDOMapping=1");
      ASSERT_NE(at, std::string::npos);
      text.replace(at, 13, "AccessType=maybe");
    }
    std::ofstream(dir + "/rig_" + n + ".eds") << text;
  }
  const Result r = run({"--bus", "vcan0", "--canopen-eds", dir});
  EXPECT_EQ(r.rc, 2);
  EXPECT_NE(r.err.find(dir + "/rig_encoder.eds:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(": object 0x2000: AccessType"), std::string::npos) << r.err;
}

TEST(SimRunCli, HelpExitsZero) {
  std::ostringstream out, err;
  const std::vector<std::string> args = {"--help"};
  EXPECT_EQ(run_command(Args(args), out, err), 0);
  EXPECT_NE(out.str().find("--lockstep"), std::string::npos);
  EXPECT_NE(out.str().find("error-frame"), std::string::npos);
}

// --rig with lateral: false: the emulated rig has no displacement node (none booted, no PDO, no
// heartbeat; its EDS is not even read from --canopen-eds), and the emulated drive can be rated
// for the rig's torque limit (--drive-rated-torque-nm sets its 0x6076).
TEST(SimRunCli, AFieldRigHasNoDisplacementNodeAndADriveRatedForIt) {
  const std::string rig = std::string(RIGDRIVE_SCENARIO_DIR) + "/../rigs/field-3km.json";
  RunConfig c;
  const std::vector<std::string> args = {
      "--bus", "vcan0", "--rig", rig, "--canopen-eds", RIGDRIVE_EDS_DIR, "--drive-rated-torque-nm",
      "4000"};
  ASSERT_FALSE(parse_run_args(Args(args), c).has_value());
  ASSERT_FALSE(load_canopen_eds(c).has_value());
  EXPECT_FALSE(c.nodes.nodes.has(rigdrive::hal::NodeRole::displacement));
  EXPECT_TRUE(c.nodes.nodes.has(rigdrive::hal::NodeRole::encoder));
  ASSERT_TRUE(c.nodes.eds.has_value());
  const auto& drive = (*c.nodes.eds)[rigdrive::hal::index(rigdrive::hal::NodeRole::drive)];
  EXPECT_EQ(drive.unsigned_value(0x6076, 0), 4'000'000u);  // mN m
  EXPECT_TRUE(
      (*c.nodes.eds)[rigdrive::hal::index(rigdrive::hal::NodeRole::displacement)].entries.empty());

  RunConfig lab;
  ASSERT_FALSE(parse_run_args(Args(std::vector<std::string>{"--bus", "vcan0"}), lab).has_value());
  EXPECT_TRUE(lab.nodes.nodes.has(rigdrive::hal::NodeRole::displacement));
}

// Without --fixed-layout, --canopen-eds or --devices the nodes are CANopen slaves from the
// shipped nodes' EDS built into the simulator (the devices the shipped config boots): the
// built-in text is the file in config/eds, byte for byte, and it is what gets loaded.
TEST(SimRunCli, ByDefaultTheNodesAreCanopenSlavesOfTheShippedEds) {
  using rigdrive::hal::NodeRole;
  for (const NodeRole r : rigdrive::hal::kNodeRoles) {
    if (!rigdrive::hal::NodeSet{}.has(r)) continue;  // the shipped three (no displacement_y)
    const std::string file =
        std::string(RIGDRIVE_EDS_DIR) + "/rig_" + std::string(rigdrive::hal::to_string(r)) + ".eds";
    std::ifstream in(file);
    std::stringstream ss;
    ss << in.rdbuf();
    ASSERT_FALSE(ss.str().empty()) << file;
    EXPECT_EQ(builtin_eds_text(r), ss.str()) << file << " differs from the built-in copy";
  }
  RunConfig c;
  ASSERT_FALSE(parse_run_args(Args(std::vector<std::string>{"--bus", "vcan0"}), c).has_value());
  ASSERT_FALSE(load_canopen_eds(c).has_value());
  ASSERT_TRUE(c.nodes.eds.has_value());
  const auto& drive = (*c.nodes.eds)[rigdrive::hal::index(NodeRole::drive)];
  EXPECT_EQ(drive.unsigned_value(0x1018, 2), 0x402u);  // the shipped drive's product code
  const auto& enc = (*c.nodes.eds)[rigdrive::hal::index(NodeRole::encoder)];
  EXPECT_EQ(enc.unsigned_value(0x1018, 2), 0x406u);
  EXPECT_NE(enc.entry(0x2000, 0), nullptr);  // the rigdrive layout's stator angle

  RunConfig fixed;
  ASSERT_FALSE(
      parse_run_args(Args(std::vector<std::string>{"--bus", "vcan0", "--fixed-layout"}), fixed)
          .has_value());
  ASSERT_FALSE(load_canopen_eds(fixed).has_value());
  EXPECT_FALSE(fixed.nodes.eds.has_value());
}

}  // namespace
}  // namespace rigdrive::plant::app
