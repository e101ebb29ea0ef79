// The config loader on hostile text: every problem becomes one ConfigError naming the
// key, never another exception; duplicate keys and numbers beyond a double are refused; every
// check the daemon's start would make is made by validation.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "rigdrive/common/strict_json.hpp"
#include "rigdrive/daemon/cli_args.hpp"
#include "rigdrive/daemon/config.hpp"

namespace rd = rigdrive::daemon;

namespace {
// The ConfigError of parsing text; fails the test if anything else (or nothing) is thrown.
rd::ConfigError error_of(const std::string& text) {
  try {
    (void)rd::parse_config_text(text, "test.json");
  } catch (const rd::ConfigError& e) {
    return e;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a ConfigError for " << text << ": " << e.what();
    return rd::ConfigError("?", "?");
  }
  ADD_FAILURE() << "accepted: " << text;
  return rd::ConfigError("?", "?");
}
}  // namespace

TEST(ConfigLoader, NumberBeyondADoubleNamesTheKey) {
  const rd::ConfigError e = error_of(R"({"loop":{"period_us":1e400}})");
  EXPECT_EQ(e.key(), "loop.period_us");
  EXPECT_NE(std::string(e.what()).find("out of range"), std::string::npos) << e.what();
  const rd::ConfigError f = error_of(R"({"limits":{"torque_max_nm":-1e999}})");
  EXPECT_EQ(f.key(), "limits.torque_max_nm");
}

TEST(ConfigLoader, DuplicateKeysAreRejectedByName) {
  EXPECT_EQ(error_of(R"({"loop":{"period_us":1000},"loop":{"period_us":2000}})").key(), "loop");
  EXPECT_EQ(error_of(R"({"loop":{"period_us":1000,"period_us":2000}})").key(), "loop.period_us");
  EXPECT_EQ(error_of(R"({"controller":{"settings":{"p1":[1,2],"p1":[3,4]}}})").key(),
            "controller.settings.p1");
  const std::string what = error_of(R"({"log_level":"info","log_level":"debug"})").what();
  EXPECT_NE(what.find("duplicate key"), std::string::npos) << what;
}

TEST(ConfigLoader, SyntaxErrorsNameTheFile) {
  for (const char* text : {"", "{", "{\"loop\":", "[1,2", "{\"a\" 1}", "\xff\xfe", "{}}",
                           "{\"loop\":{\"period_us\":01}}", "nul"}) {
    const rd::ConfigError e = error_of(text);
    EXPECT_EQ(e.key(), "") << text;
    EXPECT_NE(std::string(e.what()).find("'test.json' is not valid JSON"), std::string::npos)
        << e.what();
  }
}

TEST(ConfigLoader, HugeIntegersAreOutOfRangeNotWrapped) {
  // 2^64 - 1 + 1000 would wrap to a valid period if read as int64_t.
  const rd::ConfigError e = error_of(R"({"loop":{"period_us":18446744073709551615}})");
  EXPECT_EQ(e.key(), "loop.period_us");
  EXPECT_NE(std::string(e.what()).find("18446744073709551615"), std::string::npos) << e.what();
  EXPECT_EQ(error_of(R"({"rt":{"cpu":9223372036854775808}})").key(), "rt.cpu");
  EXPECT_EQ(error_of(R"({"rt":{"cpu":-9223372036854775808}})").key(), "rt.cpu");
}

TEST(ConfigLoader, InterfaceNamesTheKernelWouldRefuse) {
  EXPECT_EQ(error_of(R"({"bus":{"interface":"abcdefghijklmnop"}})").key(), "bus.interface");
  for (const char* name : {"a/b", "can:0", "can 0", ".", "..", "tab\t"}) {
    const std::string text = std::string(R"({"bus":{"interface":")") +
                             (std::string(name) == "tab\t" ? "tab\\t" : name) + "\"}}";
    EXPECT_EQ(error_of(text).key(), "bus.interface") << name;
  }
  // 15 characters is the longest name the kernel takes.
  EXPECT_EQ(rd::parse_config_text(R"({"bus":{"interface":"abcdefghijklmno"}})", "t").bus.interface,
            "abcdefghijklmno");
}

TEST(ConfigLoader, StartTimeChecksAreValidation) {
  EXPECT_EQ(error_of(R"({"status":{"socket":"/)" + std::string(120, 's') + "\"}}").key(),
            "status.socket");
  EXPECT_EQ(error_of(R"({"bus":{"drive_node":1}})").key(), "bus.drive_node");
  EXPECT_EQ(error_of(R"({"bus":{"encoder_node":1}})").key(), "bus.encoder_node");
  // ... and the same after the command-line overrides (rigdrived re-runs check_config).
  rd::Config c;
  rd::CliArgs a;
  a.bus = std::string(16, 'x');
  rd::apply_overrides(a, c);
  EXPECT_THROW(rd::check_config(c), rd::ConfigError);
  c = rd::Config{};
  a = rd::CliArgs{};
  a.socket = "/" + std::string(107, 's');
  rd::apply_overrides(a, c);
  EXPECT_THROW(rd::check_config(c), rd::ConfigError);
}

TEST(ConfigLoader, OversizedOrUnreadableFilesNameTheFile) {
  try {
    (void)rd::load_config_file(::testing::TempDir());  // a directory
    FAIL();
  } catch (const rd::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(::testing::TempDir()), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)rd::load_config_file("/dev/zero"), rd::ConfigError);  // larger than 1 MiB
}

TEST(StrictJson, PathsAndDuplicates) {
  nlohmann::json j;
  auto err = rigdrive::common::parse_json_strict(R"({"a":[1,{"b":1,"b":2}]})", j);
  ASSERT_TRUE(err);
  EXPECT_EQ(err->path, "a[1].b");
  err = rigdrive::common::parse_json_strict(R"({"x0":[1,2,1e400]})", j);
  ASSERT_TRUE(err);
  EXPECT_EQ(err->path, "x0[2]");
  // The same key in two different objects is fine.
  EXPECT_FALSE(
      rigdrive::common::parse_json_strict(R"({"a":{"k":1},"b":{"k":1},"k":[{"k":1}]})", j));
  EXPECT_EQ(j["b"]["k"], 1);
  // Comments only when asked for.
  EXPECT_TRUE(rigdrive::common::parse_json_strict("// c\n{}", j));
  EXPECT_FALSE(rigdrive::common::parse_json_strict("// c\n{}", j, true));
}

TEST(ConfigLoader, ControlCharactersInKeysDoNotHideTheProblem) {
  // Found by fuzzing: a key with \u0000 ended what() (a C string) before the problem.
  const rd::ConfigError e = error_of(R"({"lo\u0000op":{}})");
  EXPECT_EQ(e.key(), std::string("lo\0op", 5));
  EXPECT_STREQ(e.what(), "lo\\x00op: unknown key");
  EXPECT_STREQ(error_of(R"({"log_level":"a\u001b[31m"})").what(),
               "log_level: must be one of trace, debug, info, warn, error; got 'a\\x1b[31m'");
}

// The rig (issue 21): a file relative to the config's folder or an inline object; its limit is
// the daemon's; the keys it replaced are refused saying where they went; bad rigs name the
// file, the key and the value.
TEST(ConfigLoader, TheRigIsReadFromItsFileOrInlineAndItsLimitIsTheDaemons) {
  const std::string dir = ::testing::TempDir() + "rigdrive-config-rig";
  std::filesystem::create_directories(dir + "/rigs");
  {
    std::ofstream f(dir + "/rigs/r.json");
    f << R"({"I1": 0.059, "K_tor": 14.07, "torque_limit_nm": 0.05, "slew_limit_nm_per_s": 10})";
  }
  const rd::Config c = rd::parse_config_text(R"({"rig": "rigs/r.json"})", "t.json", {}, dir);
  EXPECT_DOUBLE_EQ(c.rig.model.I1_kgm2, 0.059);
  EXPECT_DOUBLE_EQ(c.rig.model.K_tor_nm_per_rad, 14.07);
  EXPECT_DOUBLE_EQ(c.rig.model.I2_kgm2, 1.9e-3);  // left out: the paper's
  EXPECT_DOUBLE_EQ(c.limits.torque_max_nm, 0.05);
  EXPECT_EQ(c.rig_file, "rigs/r.json");
  const rd::Config inl = rd::parse_config_text(R"({"rig": {"torque_limit_nm": 0.08}})", "t.json");
  EXPECT_DOUBLE_EQ(inl.limits.torque_max_nm, 0.08);
  // The effective config carries the rig inline, and reads back to the same rig.
  const rd::Config back = rd::parse_config(rd::to_json(c));
  EXPECT_DOUBLE_EQ(back.rig.model.I1_kgm2, 0.059);
  EXPECT_DOUBLE_EQ(back.limits.torque_max_nm, 0.05);
  EXPECT_EQ(rd::to_json(back), rd::to_json(c));
  // bus.sim.rig: the simulated rig may differ from the one the controller designs from.
  const rd::Config sim = rd::parse_config_text(
      R"({"rig": "rigs/r.json", "bus": {"sim": {"rig": {"K_tor": 10}}}})", "t.json", {}, dir);
  ASSERT_TRUE(sim.bus.sim.rig.has_value());
  EXPECT_DOUBLE_EQ(sim.bus.sim.rig->model.K_tor_nm_per_rad, 10.0);
  EXPECT_DOUBLE_EQ(sim.rig.model.K_tor_nm_per_rad, 14.07);
  std::filesystem::remove_all(dir);
}

TEST(ConfigLoader, BadRigsAndMovedKeysNameTheFileTheKeyAndTheValue) {
  const std::string dir = ::testing::TempDir() + "rigdrive-config-badrig";
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/neg.json") << R"({"I2": -0.002})";
  std::ofstream(dir + "/unknown.json") << R"({"K_torsion": 4})";
  std::ofstream(dir + "/text.json") << R"({"K_tor": "stiff"})";
  struct Case {
    std::string text, key;
    std::vector<std::string> needles;
  };
  const std::vector<Case> cases{
      {R"({"rig": "missing.json"})", "rig", {"missing.json"}},
      {R"({"rig": "neg.json"})", "rig", {"neg.json", "I2", "-0.002"}},
      {R"({"rig": "unknown.json"})", "rig", {"unknown.json", "K_torsion", "unknown"}},
      {R"({"rig": "text.json"})", "rig", {"text.json", "K_tor", "number"}},
      {R"({"rig": {"I1": 0}})", "rig", {"I1", "0"}},
      {R"({"rig": 5})", "rig", {"rig file's path or a rig object"}},
      {R"({"rig": {"torque_limit_nm": 5}})", "rig.torque_limit_nm", {"5", "RPDO"}},
      {R"({"limits": {"torque_max_nm": 0.1}})", "limits.torque_max_nm", {"rig file"}},
      {R"({"bus": {"sim": {"rig": {"lateral": false, "e": 0.01}}}})", "bus.sim.rig", {"e", "lateral: false"}},
  };
  for (const auto& c : cases) {
    try {
      (void)rd::parse_config_text(c.text, "t.json", {}, dir);
      ADD_FAILURE() << "accepted: " << c.text;
    } catch (const rd::ConfigError& e) {
      EXPECT_EQ(e.key(), c.key) << c.text << " -> " << e.what();
      for (const auto& n : c.needles)
        EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << c.text << " -> " << e.what();
    }
  }
  std::filesystem::remove_all(dir);
}
