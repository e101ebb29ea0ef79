// Config: defaults, every kind of bad input names its key, round trip, CLI overrides.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "rigdrive/daemon/cli_args.hpp"
#include "rigdrive/daemon/config.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"

namespace rd = rigdrive::daemon;
using nlohmann::json;

namespace {
// The ConfigError parse_config raises for doc: its key and its whole message ("<no error>").
std::pair<std::string, std::string> config_error(const json& doc,
                                                 const rd::ControllerValidator& v = {}) {
  try {
    (void)rd::parse_config(doc, v);
  } catch (const rd::ConfigError& e) {
    return {e.key(), e.what()};
  }
  return {"<no error>", "<no error>"};
}
std::string error_key(const json& doc, const rd::ControllerValidator& v = {}) {
  return config_error(doc, v).first;
}
std::string error_text(const json& doc) {
  return config_error(doc).second;
}
}  // namespace

TEST(Config, EmptyObjectGivesDefaults) {
  const rd::Config c = rd::parse_config(json::object());
  EXPECT_EQ(c.loop.period_ns, 1'000'000);
  EXPECT_EQ(c.bus.drive_node, 0x10);
  EXPECT_EQ(c.persistence.state_dir, "/var/lib/rigdrive");
  EXPECT_EQ(c.status.socket_path, "/run/rigdrive/rigdrive.sock");
  EXPECT_FALSE(c.loop.start_armed);
}

TEST(Config, UnknownKeysAreRejectedWithTheirPath) {
  EXPECT_EQ(error_key({{"bogus", 1}}), "bogus");
  EXPECT_EQ(error_key({{"loop", {{"period_ms", 1}}}}), "loop.period_ms");
  EXPECT_EQ(error_key({{"rt", {{"priority", 80}}}}), "rt.priority");
}

TEST(Config, WrongTypesNameTheKey) {
  EXPECT_EQ(error_key({{"loop", {{"period_us", "1000"}}}}), "loop.period_us");
  EXPECT_EQ(error_key({{"loop", {{"period_us", 1000.5}}}}), "loop.period_us");
  EXPECT_EQ(error_key({{"loop", {{"start_armed", 1}}}}), "loop.start_armed");
  EXPECT_EQ(error_key({{"bus", 5}}), "bus");
  EXPECT_EQ(error_key({{"bus", {{"interface", 3}}}}), "bus.interface");
  EXPECT_EQ(error_key(json::array()), "");
}

TEST(Config, OutOfRangeNamesTheKey) {
  EXPECT_EQ(error_key({{"loop", {{"period_us", 10}}}}), "loop.period_us");
  EXPECT_EQ(error_key({{"rt", {{"fifo_priority", 100}}}}), "rt.fifo_priority");
  EXPECT_EQ(error_key({{"bus", {{"drive_node", 128}}}}), "bus.drive_node");
  EXPECT_EQ(error_key({{"bus", {{"drive_node", 32}}}}), "bus");  // collides with encoder_node
  EXPECT_EQ(error_key({{"limits", {{"torque_max_nm", -1.0}}}}), "limits.torque_max_nm");
  EXPECT_EQ(error_key({{"log_level", "loud"}}), "log_level");
  EXPECT_EQ(error_key({{"faults", {{"heartbeat_timeout_ms", 1}}}}), "faults.heartbeat_timeout_ms");
}

// loop.lockstep only makes sense against a simulator in lock-step: against the embedded one in
// real time it is refused by name; against a CAN interface the daemon cannot know, so it runs.
TEST(Config, LockStepLoopNeedsALockStepEmbeddedSimulator) {
  EXPECT_FALSE(rd::parse_config(json::object()).loop.lockstep);
  const json embedded_lockstep = {{"bus", {{"interface", "sim"}}}, {"loop", {{"lockstep", true}}}};
  EXPECT_TRUE(rd::parse_config(embedded_lockstep).loop.lockstep);
  EXPECT_EQ(error_key({{"bus", {{"interface", "sim"}, {"sim", {{"mode", "realtime"}}}}},
                       {"loop", {{"lockstep", true}}}}),
            "loop.lockstep");
  EXPECT_EQ(error_key({{"loop", {{"lockstep", "yes"}}}}), "loop.lockstep");
  const json vcan = {{"bus", {{"interface", "vcan0"}}}, {"loop", {{"lockstep", true}}}};
  EXPECT_TRUE(rd::parse_config(vcan).loop.lockstep);
}

TEST(Config, ControllerValidatorErrorIsReportedUnderController) {
  auto reject = [](const rd::Config&) -> std::optional<std::string> {
    return std::string("P fails (38)");
  };
  try {
    (void)rd::parse_config(json::object(), reject);
    FAIL() << "no error";
  } catch (const rd::ConfigError& e) {
    EXPECT_EQ(e.key(), "controller");
    EXPECT_NE(std::string(e.what()).find("(38)"), std::string::npos);
  }
}

TEST(Config, ControllerSettingsBecomeText) {
  const rd::Config c = rd::parse_config(
      {{"controller",
        {{"name", "pid"},
         {"settings", {{"gamma_f", 9}, {"law", "literal"}, {"k1", {1.5, 2, 3, 4}}}}}}});
  EXPECT_EQ(c.controller.name, "pid");
  ASSERT_EQ(c.controller.settings.size(), 3u);
  // nlohmann objects iterate in key order.
  EXPECT_EQ(c.controller.settings[0], (std::pair<std::string, std::string>{"gamma_f", "9"}));
  EXPECT_EQ(c.controller.settings[1].second, "1.5,2,3,4");
  EXPECT_EQ(c.controller.settings[2].second, "literal");
  EXPECT_EQ(error_key({{"controller", {{"settings", {{"k1", {1, "x"}}}}}}}),
            "controller.settings.k1");
}

TEST(Config, ToJsonRoundTrips) {
  rd::Config c;
  c.bus.interface = "vcan0";
  c.loop.period_ns = 5'000'000;
  c.rt.cpu = 1;
  c.controller.settings = {{"gamma_f", "9"}, {"law", "literal"}};
  c.faults.pdo_missing_cycles = 3;
  c.loop.lockstep = true;
  const json j = rd::to_json(c);
  const rd::Config back = rd::parse_config(j);
  EXPECT_EQ(rd::to_json(back), j);
  EXPECT_EQ(back.loop.period_ns, 5'000'000);
  EXPECT_TRUE(back.loop.lockstep);
  EXPECT_EQ(back.controller.settings, c.controller.settings);
}

TEST(Config, FileErrors) {
  EXPECT_THROW((void)rd::load_config_file("/nonexistent/rigdrive.json"), rd::ConfigError);
  const std::string path = ::testing::TempDir() + "/bad.json";
  std::ofstream(path) << "{\"loop\": {\"period_us\": 1000,}";
  try {
    (void)rd::load_config_file(path);
    FAIL();
  } catch (const rd::ConfigError& e) {
    EXPECT_EQ(e.key(), "");
    EXPECT_NE(std::string(e.what()).find("not valid JSON"), std::string::npos);
  }
  std::remove(path.c_str());
}

TEST(Config, ExampleConfigIsValid) {
  const rd::Config c = rd::load_config_file(RIGDRIVE_EXAMPLE_CONFIG);
  EXPECT_GT(c.loop.period_ns, 0);
}

TEST(Cli, ParsesOverrides) {
  const char* argv[] = {"rigdrived",   "--config", "x.json",     "--bus",        "vcan0",
                        "--period-us", "5000",     "--armed",    "--foreground", "--state-dir",
                        "/tmp/s",      "--socket", "/tmp/s.sock"};
  auto r = rd::parse_cli(argv);
  ASSERT_TRUE(std::holds_alternative<rd::CliArgs>(r));
  const auto& a = std::get<rd::CliArgs>(r);
  rd::Config c;
  rd::apply_overrides(a, c);
  EXPECT_EQ(a.config_path, "x.json");
  EXPECT_EQ(c.bus.interface, "vcan0");
  EXPECT_EQ(c.loop.period_ns, 5'000'000);
  EXPECT_TRUE(c.loop.start_armed);
  EXPECT_EQ(c.persistence.state_dir, "/tmp/s");
  EXPECT_EQ(c.status.socket_path, "/tmp/s.sock");
  EXPECT_TRUE(a.foreground);
}

TEST(Cli, LatencyTestCycles) {
  const char* ok[] = {"rigdrived", "--latency-test", "60000"};
  auto r = rd::parse_cli(ok);
  ASSERT_TRUE(std::holds_alternative<rd::CliArgs>(r));
  EXPECT_EQ(std::get<rd::CliArgs>(r).latency_test_cycles, 60000);
  for (const char* bad : {"0", "-5", "12x", "", "2000000000"}) {
    const char* argv[] = {"rigdrived", "--latency-test", bad};
    auto e = rd::parse_cli(argv);
    ASSERT_TRUE(std::holds_alternative<rd::CliError>(e)) << bad;
    EXPECT_NE(std::get<rd::CliError>(e).message.find("--latency-test"), std::string::npos) << bad;
  }
}

TEST(Config, StatusMaxClients) {
  EXPECT_EQ(rd::parse_config(json::object()).status.max_clients, 32);
  EXPECT_EQ(rd::parse_config({{"status", {{"max_clients", 64}}}}).status.max_clients, 64);
  EXPECT_EQ(error_key({{"status", {{"max_clients", 0}}}}), "status.max_clients");
  EXPECT_EQ(error_key({{"status", {{"max_clients", 2.5}}}}), "status.max_clients");
}

TEST(Cli, RejectsBadArguments) {
  const char* unknown[] = {"rigdrived", "--frobnicate"};
  const char* missing[] = {"rigdrived", "--bus"};
  const char* bad_period[] = {"rigdrived", "--period-us", "12x"};
  const char* small_period[] = {"rigdrived", "--period-us", "5"};
  for (auto argv :
       {std::span<const char* const>(unknown), std::span<const char* const>(missing),
        std::span<const char* const>(bad_period), std::span<const char* const>(small_period)}) {
    auto r = rd::parse_cli(argv);
    ASSERT_TRUE(std::holds_alternative<rd::CliError>(r)) << argv[1];
    EXPECT_FALSE(std::get<rd::CliError>(r).message.empty());
  }
}

TEST(Config, CanopenSectionParsesAndRoundTrips) {
  const json doc = {
      {"bus",
       {{"canopen",
         {{"boot", true},
          {"sdo_timeout_ms", 250},
          {"nodes",
           {{"drive", {{"eds", "eds/d.eds"}, {"device_type", 131474}, {"product_code", 1026}}},
            {"encoder", {{"eds", "/abs/e.eds"}}},
            {"displacement", {{"eds", "p.eds"}, {"vendor_id", 4294967295LL}}}}}}}}}};
  rd::Config c = rd::parse_config(doc);
  EXPECT_TRUE(c.bus.canopen.boot);
  EXPECT_EQ(c.bus.canopen.sdo_timeout_ms, 250);
  EXPECT_EQ(c.bus.canopen.nodes[0].device_type, 131474);
  EXPECT_FALSE(c.bus.canopen.nodes[0].vendor_id);
  EXPECT_EQ(c.bus.canopen.nodes[2].vendor_id, 4294967295LL);
  const rd::Config again = rd::parse_config(rd::to_json(c));
  EXPECT_EQ(rd::to_json(again), rd::to_json(c));
  // EDS paths: relative to the config file's directory, absolute as given.
  c.bus.canopen.base_dir = "/etc/rigdrive";
  EXPECT_EQ(rd::eds_path(c.bus.canopen, 0), "/etc/rigdrive/eds/d.eds");
  EXPECT_EQ(rd::eds_path(c.bus.canopen, 1), "/abs/e.eds");
}

TEST(Config, CanopenBadInputNamesTheKey) {
  EXPECT_EQ(error_key({{"bus", {{"canopen", {{"boot", true}}}}}}), "bus.canopen.nodes.drive.eds");
  EXPECT_EQ(error_key({{"bus", {{"canopen", {{"nodes", {{"drive", {{"colour", 1}}}}}}}}}}),
            "bus.canopen.nodes.drive.colour");
  EXPECT_EQ(error_key({{"bus", {{"canopen", {{"nodes", {{"pump", json::object()}}}}}}}}),
            "bus.canopen.nodes.pump");
  EXPECT_EQ(error_key({{"bus", {{"canopen", {{"nodes", {{"drive", {{"revision", -1}}}}}}}}}}),
            "bus.canopen.nodes.drive.revision");
  EXPECT_EQ(error_key({{"bus", {{"canopen", {{"sdo_timeout_ms", 0}}}}}}),
            "bus.canopen.sdo_timeout_ms");
}

TEST(Config, ExampleConfigDescribesTheSimulatorsCanopenNodes) {
  const rd::Config c = rd::load_config_file(RIGDRIVE_EXAMPLE_CONFIG);
  // A real drive needs the boot (remap, CST, 0x6072 read): the shipped config serves it, and
  // `rigdrive-sim run` plays these same nodes as CANopen slaves by default.
  EXPECT_TRUE(c.bus.canopen.boot);
  for (std::size_t r = 0; r < 3; ++r) {
    EXPECT_FALSE(c.bus.canopen.nodes[r].eds.empty()) << r;
    std::ifstream f(rd::eds_path(c.bus.canopen, r));
    EXPECT_TRUE(f.good()) << rd::eds_path(c.bus.canopen, r);
  }
  EXPECT_EQ(c.bus.canopen.nodes[0].device_type, 0x00020192);
}

// The bus's bit rate bounds the period (hal/codec/bus_budget.hpp): the shipped 1 ms loop fits at
// 1 Mbit/s (66 %) and is refused at 500 kbit/s with the figures and the shortest period in the
// message; the embedded simulator bus has no bit rate and is not checked.
TEST(Config, APeriodTheBusCannotCarryIsRefusedWithTheFigures) {
  const json fits = {{"bus", {{"interface", "can0"}}}, {"loop", {{"period_us", 1000}}}};
  EXPECT_EQ(rd::parse_config(fits).bus.bitrate_bit_s, 1'000'000);
  EXPECT_NEAR(rd::worst_case_bus_load(rd::parse_config(fits)).load, 0.6626, 1e-4);
  const json slow = {{"bus", {{"interface", "can0"}, {"bitrate", 500000}}},
                     {"loop", {{"period_us", 1000}}}};
  EXPECT_EQ(error_key(slow), "loop.period_us");
  try {
    (void)rd::parse_config(slow);
  } catch (const rd::ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("132.5 %"), std::string::npos) << m;
    EXPECT_NE(m.find("500000 bit/s"), std::string::npos) << m;
    EXPECT_NE(m.find("shortest period at 70 %: 1900 us"), std::string::npos) << m;
  }
  const json slow_but_long = {{"bus", {{"interface", "can0"}, {"bitrate", 500000}}},
                              {"loop", {{"period_us", 2000}}}};
  EXPECT_NO_THROW((void)rd::parse_config(slow_but_long));
  const json embedded = {{"bus", {{"interface", "sim"}, {"bitrate", 10000}}},
                         {"loop", {{"period_us", 1000}}}};
  EXPECT_NO_THROW((void)rd::parse_config(embedded));
  EXPECT_EQ(error_key({{"bus", {{"bitrate", 5000}}}}), "bus.bitrate");
  EXPECT_EQ(error_key({{"bus", {{"bitrate", "1M"}}}}), "bus.bitrate");
}

// bus.signals (hal/codec/signal_map.hpp): the map is checked as a whole before anything moves,
// and what the loop needs of it is named.
TEST(Config, TheSignalMapIsCheckedAndWhatTheLoopNeedsIsNamed) {
  const rd::Config d = rd::parse_config(json::object());
  EXPECT_TRUE(d.bus.signals == rigdrive::hal::rigdrive_signal_map());
  // A stator encoder gives both of its signals or none (which controller may then run is
  // rigdrived's check: RigdrivedCli.ARigWithoutAStatorEncoderRunsOnlyTheLawsThatNeedNoTheta).
  EXPECT_EQ(error_key({{"bus", {{"signals", {{"map", {{"stator_rate", nullptr}}}}}}}}),
            "bus.signals");
  EXPECT_NE(error_text({{"bus", {{"signals", {{"map", {{"stator_rate", nullptr}}}}}}}})
                .find("stator_rate is not mapped but stator_angle is"),
            std::string::npos);
  EXPECT_NE(error_text({{"bus", {{"signals", {{"displacement", "none"}}}}}})
                .find("rotor_x is not mapped: a rig with lateral motion"),
            std::string::npos);
  // A device unit is read at boot: without the boot its scale would be a guess.
  EXPECT_EQ(error_key({{"bus", {{"signals", {{"encoder", "cia406"}}}}}}),
            "bus.signals.map.stator_angle.unit");
  EXPECT_EQ(error_key({{"bus", {{"signals", {{"map", {{"rotor_x", {{"scale", 0}}}}}}}}}}),
            "bus.signals.map.rotor_x.scale");
  EXPECT_EQ(error_key({{"bus", {{"signals", {{"drive", "cia999"}}}}}}), "bus.signals.drive");
  EXPECT_NE(error_text({{"bus", {{"signals", {{"map", {{"rotor_y", {{"object", "0x2100"}}}}}}}}}})
                .find("rotor_y (displacement 0x2100sub0): the same object as rotor_x"),
            std::string::npos);
  // A field rig (lateral: false) has no probes: none are mapped, and mapping one is refused.
  const json field_rig = {{"lateral", false}, {"I1", 1.0}, {"I2", 1.0}, {"K_tor", 10.0}};
  EXPECT_FALSE(
      rd::parse_config({{"rig", field_rig}}).bus.signals.has(rigdrive::hal::Signal::rotor_x));
  EXPECT_NE(error_text({{"rig", field_rig}, {"bus", {{"signals", {{"displacement", "rigdrive"}}}}}})
                .find("the rig has no displacement node"),
            std::string::npos);
}

// The probes as two nodes (displacement "cia404-pair"): the rig has the displacement_y node, with
// its own id (bus.displacement_y_node, which must not be another node's), its own EDS for the
// boot, and its TPDO and heartbeat on the bus budget. The shipped CiA 406 config maps them so.
TEST(Config, TheProbesAsTwoNodesAddADisplacementYNode) {
  using rigdrive::hal::NodeRole;
  const json pair = {
      {"bus", {{"interface", "can0"}, {"signals", {{"displacement", "cia404-pair"}}}}}};
  // The CiA 404 unit is read at boot: without the boot the map is refused by name.
  EXPECT_EQ(error_key(pair), "bus.signals.map.rotor_x.unit");
  const std::string dir = std::filesystem::path(RIGDRIVE_EXAMPLE_CONFIG).parent_path().string();
  const rd::Config c = rd::load_config_file(dir + "/rigdrive-cia406.json");
  EXPECT_TRUE(rd::node_roles(c).has(NodeRole::displacement_y));
  EXPECT_EQ(rd::node_ids(c).displacement_y, 0x31);
  EXPECT_EQ(c.bus.signals[rigdrive::hal::Signal::rotor_y].node, NodeRole::displacement_y);
  const auto y_pdos = rd::boot_configs(c)[rigdrive::hal::index(NodeRole::displacement_y)].pdos;
  ASSERT_TRUE(y_pdos.has_value());
  EXPECT_EQ(y_pdos->size(), 1u);
  const rd::Config one_node = rd::parse_config({{"bus", {{"interface", "can0"}}}});
  EXPECT_FALSE(rd::node_roles(one_node).has(NodeRole::displacement_y));

  json doc = json::parse(std::ifstream(dir + "/rigdrive-cia406.json"), nullptr, true, true);
  doc["rig"] = dir + "/rigs/paper-lab.json";
  for (auto& [role, n] : doc["bus"]["canopen"]["nodes"].items())
    n["eds"] = dir + "/" + n["eds"].get<std::string>();
  json same_id = doc;
  same_id["bus"]["displacement_y_node"] = 48;
  EXPECT_EQ(error_key(same_id), "bus.displacement_y_node");
  json no_eds = doc;
  no_eds["bus"]["canopen"]["nodes"].erase("displacement_y");
  EXPECT_EQ(error_key(no_eds), "bus.canopen.nodes.displacement_y.eds");
}

// A rig without a stator encoder (encoder "none"): the encoder is not one of the rig's nodes (never
// booted, awaited or on the bus budget), the estimator is told so, and an encoder EDS left in the
// config is a mistake named as such.
TEST(Config, ARigWithoutAStatorEncoderHasNoEncoderNode) {
  using rigdrive::hal::NodeRole;
  const json no_encoder = {{"bus", {{"interface", "can0"}, {"signals", {{"encoder", "none"}}}}}};
  const rd::Config c = rd::parse_config(no_encoder);
  EXPECT_FALSE(c.bus.signals.has(rigdrive::hal::Signal::stator_angle));
  EXPECT_FALSE(rd::node_roles(c).has(NodeRole::encoder));
  EXPECT_TRUE(rd::node_roles(c).has(NodeRole::drive));
  EXPECT_TRUE(rd::node_roles(c).has(NodeRole::displacement));
  const rd::Config with = rd::parse_config({{"bus", {{"interface", "can0"}}}});
  EXPECT_TRUE(rd::node_roles(with).has(NodeRole::encoder));
  // One TPDO and one heartbeat fewer per cycle.
  EXPECT_LT(rd::worst_case_bus_load(c).load, rd::worst_case_bus_load(with).load);
  const rd::RtLoopParams p = rd::rt_loop_params(c);
  EXPECT_FALSE(p.nodes.has(NodeRole::encoder));
  EXPECT_FALSE(p.estimator.stator_encoder);
  EXPECT_TRUE(rd::rt_loop_params(with).estimator.stator_encoder);

  json named = no_encoder;
  named["bus"]["canopen"] = {{"nodes", {{"encoder", {{"eds", "eds/rig_encoder.eds"}}}}}};
  EXPECT_EQ(error_key(named), "bus.canopen.nodes.encoder.eds");
  EXPECT_NE(error_text(named).find("the rig has no encoder node (bus.signals maps nothing on it)"),
            std::string::npos)
      << error_text(named);
}

TEST(Config, TheCia406ConfigMapsItsDevicesWithinTheirEds) {
  const std::string dir = std::filesystem::path(RIGDRIVE_EXAMPLE_CONFIG).parent_path().string();
  const rd::Config c = rd::load_config_file(dir + "/rigdrive-cia406.json");
  using rigdrive::hal::Signal;
  EXPECT_EQ(c.bus.signals[Signal::stator_angle].index, 0x6004);
  EXPECT_EQ(c.bus.signals[Signal::rotor_x].index, 0x9130);
  EXPECT_TRUE(c.bus.canopen.boot);
  // More signals on the encoder than its one TPDO carries: refused, naming the EDS.
  json doc = json::parse(std::ifstream(dir + "/rigdrive-cia406.json"), nullptr, true, true);
  doc["bus"]["signals"]["map"] = {
      {"rotor_x", {{"node", "encoder"}, {"object", "0x6004"}, {"sub", 0}}},
  };
  const std::string tmp = std::filesystem::temp_directory_path() / "rigdrive-cia406-bad.json";
  std::ofstream(tmp) << doc.dump();
  try {
    (void)rd::load_config_file(tmp);
    ADD_FAILURE() << "accepted";
  } catch (const rd::ConfigError& e) {
    EXPECT_EQ(e.key(), "bus.signals") << e.what();
  }
  doc["bus"]["signals"]["map"] = {
      {"rotor_x", {{"node", "encoder"}, {"object", "0x6005"}, {"sub", 0}, {"type", "INTEGER16"}}}};
  doc["bus"]["signals"]["map"]["stator_rate"] = nullptr;
  doc["bus"]["signals"]["map"]["rotor_y"] = {{"scale", 1e-6}};
  std::ofstream(tmp) << doc.dump();
  try {
    (void)rd::load_config_file(tmp);
    ADD_FAILURE() << "accepted";
  } catch (const rd::ConfigError& e) {
    // stator_rate unmapped is the first problem the checks find.
    EXPECT_EQ(e.key(), "bus.signals") << e.what();
  }
  std::filesystem::remove(tmp);
}

// The gearbox: the limit is the string's, the drive's maximum the motor's times ratio times
// efficiency (rt_loop_config.hpp drive_unit_problem; check_config for the fixed layout's unit).
TEST(Config, TheTorqueLimitIsCheckedThroughTheGearbox) {
  const auto geared = [](double limit) {
    return json{
        {"rig", {{"gear_ratio", 10.0}, {"gear_efficiency", 0.9}, {"torque_limit_nm", limit}}}};
  };
  // The fixed layout carries 0.1 N m on the motor: 0.9 N m on the string.
  EXPECT_NO_THROW((void)rd::parse_config(geared(0.85)));
  EXPECT_EQ(error_key(geared(0.95)), "rig.torque_limit_nm");
  EXPECT_EQ(error_key({{"rig", {{"gear_ratio", 0.0}}}}), "rig");
  EXPECT_NE(
      error_text({{"rig", {{"gear_efficiency", 1.5}}}}).find("gear_efficiency must be in (0, 1]"),
      std::string::npos);
  const rd::Config c = rd::parse_config(geared(0.85));
  rigdrive::hal::BootResult r;
  r.rated_torque_mnm = 10;
  r.max_torque_permille = 10000;
  EXPECT_FALSE(rd::drive_unit_problem(c, r));
  r.max_torque_permille = 9000;  // 0.09 N m x 9 = 0.81 N m on the string
  const auto p = rd::drive_unit_problem(c, r);
  ASSERT_TRUE(p);
  EXPECT_NE(p->find("x gear 10.000000 x efficiency 0.900000 = 0.810000 N m on the string"),
            std::string::npos)
      << *p;
}

// The identity a config leaves out is the EDS's (0x1000 / 0x1018 defaults), and each expected value
// says where it comes from; the PDOs the node's EDS has are known to the boot (it switches off the
// ones the map does not use).
TEST(Config, TheBootChecksTheEdsIdentityWhereTheConfigGivesNone) {
  const std::string dir = std::filesystem::path(RIGDRIVE_EXAMPLE_CONFIG).parent_path().string();
  json doc = json::parse(std::ifstream(dir + "/rigdrive-cia406.json"), nullptr, true, true);
  doc["bus"]["canopen"]["nodes"]["encoder"] = {{"eds", "eds/cia406_encoder.eds"},
                                               {"product_code", 0x4060}};
  const std::string tmp = dir + "/.rigdrive-identity-test.json";
  std::ofstream(tmp) << doc.dump();
  const rd::Config c = rd::load_config_file(tmp);
  std::filesystem::remove(tmp);
  const auto boots = rd::boot_configs(c);
  const auto& enc = boots[rigdrive::hal::index(rigdrive::hal::NodeRole::encoder)];
  EXPECT_EQ(enc.product_code, 0x4060u);
  EXPECT_EQ(enc.identity_from[2], "config");
  EXPECT_EQ(enc.vendor_id, 0x0E5Du);
  EXPECT_EQ(enc.identity_from[1], "EDS");
  EXPECT_EQ(enc.device_type, 0x00020196u);
  EXPECT_EQ(enc.identity_from[0], "EDS");
  EXPECT_EQ(enc.revision, 0x00010000u);
  EXPECT_EQ(enc.tpdos, 1);
  EXPECT_EQ(enc.rpdos, 0);
  const auto& drive = boots[rigdrive::hal::index(rigdrive::hal::NodeRole::drive)];
  EXPECT_EQ(drive.tpdos, 2);
  EXPECT_EQ(drive.rpdos, 1);
  ASSERT_TRUE(drive.pdos.has_value());
  EXPECT_EQ(drive.pdos->size(), 3u);
}

// bus.canopen.nodes.ROLE.sdo: objects the boot writes; each checked against the node's EDS.
TEST(Config, ConfiguredSdoWritesAreCheckedAgainstTheEds) {
  const std::string dir = std::filesystem::path(RIGDRIVE_EXAMPLE_CONFIG).parent_path().string();
  const auto with_writes = [&](const json& writes) -> std::string {
    json doc = json::parse(std::ifstream(RIGDRIVE_EXAMPLE_CONFIG), nullptr, true, true);
    doc["bus"]["canopen"]["nodes"]["drive"]["sdo"] = writes;
    const std::string tmp = dir + "/.rigdrive-sdo-test.json";
    std::ofstream(tmp) << doc.dump();
    std::string out;
    try {
      const rd::Config c = rd::load_config_file(tmp);
      const auto boots = rd::boot_configs(c);
      const auto& w = boots[0].writes;
      out = w.empty() ? "no writes"
                      : "ok " + std::to_string(w[0].index) + " " + std::to_string(w[0].size);
    } catch (const rd::ConfigError& e) {
      out = e.what();
    }
    std::filesystem::remove(tmp);
    return out;
  };
  EXPECT_EQ(with_writes(json::parse(R"([{"index": "0x6072", "sub": 0, "value": 3000}])")),
            "ok 24690 2");
  EXPECT_NE(with_writes(json::parse(R"([{"index": "0x6041", "sub": 0, "value": 1}])"))
                .find("bus.canopen.nodes.drive.sdo[0]: 0x6041sub0 is not writable"),
            std::string::npos);
  EXPECT_NE(with_writes(json::parse(R"([{"index": "0x6072", "sub": 0, "value": 70000}])"))
                .find("bus.canopen.nodes.drive.sdo[0].value: 70000 does not fit 0x6072sub0"),
            std::string::npos);
  EXPECT_NE(with_writes(json::parse(R"([{"index": "0x2FFF", "sub": 0, "value": 1}])"))
                .find("0x2FFFsub0 is not in"),
            std::string::npos);
  EXPECT_NE(with_writes(json::parse(R"([{"index": "0x6072", "value": 1}])"))
                .find("bus.canopen.nodes.drive.sdo[0].sub: required"),
            std::string::npos);
  EXPECT_NE(with_writes(json::parse(R"({"index": "0x6072"})")).find("must be an array"),
            std::string::npos);
}
