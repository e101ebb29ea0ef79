// rigdrived's command line and config handling as a process: bad input → one message naming
// the problem and exit code 2 before anything starts; --check-config prints the effective config.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../e2e/process.hpp"

using rigdrive::test::Child;

namespace {
struct Outcome {
  int code;
  std::string out;
};
Outcome run_rigdrived(std::vector<std::string> args) {
  const std::string log =
      ::testing::TempDir() + "/rigdrived-cli-" + std::to_string(::getpid()) + ".log";
  std::filesystem::remove(log);
  args.insert(args.begin(), RIGDRIVED_BIN);
  Child c(args, log);
  const auto rc = c.wait_for(20000);
  return {rc.value_or(-1), c.log_tail(20000)};
}
std::string write_config(const std::string& name, const std::string& text) {
  const std::string p = ::testing::TempDir() + "/" + name;
  std::ofstream(p) << text;
  return p;
}
}  // namespace

TEST(RigdrivedCli, UnknownArgumentIsExit2) {
  const Outcome r = run_rigdrived({"--frobnicate"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("unknown argument '--frobnicate'"), std::string::npos) << r.out;
}

TEST(RigdrivedCli, MissingConfigFileIsExit2) {
  const Outcome r = run_rigdrived({"--config", "/nonexistent/rigdrive.json"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("/nonexistent/rigdrive.json"), std::string::npos) << r.out;
}

TEST(RigdrivedCli, BadConfigNamesTheKeyAndExits2) {
  struct Case {
    std::string text, key;
  };
  const Case cases[] = {
      {R"({"loop": {"period_us": "fast"}})", "loop.period_us"},
      {R"({"loop": {"perod_us": 1000}})", "loop.perod_us"},
      {R"({"rt": {"fifo_priority": 200}})", "rt.fifo_priority"},
      {R"({"controller": {"name": "magic"}})", "unknown controller 'magic'"},
      {R"({"controller": {"settings": {"gamma_q": 1}}})", "gamma_q"},
      // A P that is not positive definite fails the design check.
      {R"({"controller": {"settings": {"p1": [-1, -1, -1, -1]}}})", "controller"},
      {"{ not json", "not valid JSON"},
  };
  int i = 0;
  for (const auto& c : cases) {
    const std::string path = write_config("bad" + std::to_string(i++) + ".json", c.text);
    const Outcome r = run_rigdrived({"--check-config", path});
    EXPECT_EQ(r.code, 2) << c.text << "\n" << r.out;
    EXPECT_NE(r.out.find(c.key), std::string::npos) << c.text << "\n" << r.out;
  }
}

TEST(RigdrivedCli, BadOverrideIsExit2) {
  const Outcome r = run_rigdrived({"--config", RIGDRIVE_EXAMPLE_CONFIG, "--period-us", "abc"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("--period-us"), std::string::npos) << r.out;
}

TEST(RigdrivedCli, CheckConfigPrintsTheEffectiveConfigWithOverrides) {
  const Outcome r = run_rigdrived({"--check-config", RIGDRIVE_EXAMPLE_CONFIG, "--bus", "vcan7",
                                   "--period-us", "2500", "--armed", "--state-dir", "/tmp/x"});
  ASSERT_EQ(r.code, 0) << r.out;
  // The effective config (stdout), then the sampled loop's margins at that period (stderr).
  const auto at = r.out.find("loop check: ");
  ASSERT_NE(at, std::string::npos) << r.out;
  const std::string check = r.out.substr(at);
  for (const char* part :
       {"T = 2.5 ms", "spectral radius", "gain margin", "phase margin", "holds up to T ="}) {
    EXPECT_NE(check.find(part), std::string::npos) << part << " in " << check;
  }
  const auto j = nlohmann::json::parse(r.out.substr(0, at), nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.out;
  EXPECT_EQ(j["bus"]["interface"], "vcan7");
  EXPECT_EQ(j["loop"]["period_us"], 2500);
  EXPECT_EQ(j["loop"]["start_armed"], true);
  EXPECT_EQ(j["persistence"]["state_dir"], "/tmp/x");
}

TEST(RigdrivedCli, ControllerFailingThePeriodCheckIsExit2WithItsMargins) {
  // The paper's continuous-time gains at 20 ms: refused before anything starts, the message
  // names the period, the spectral radius and the longest period at which they would hold.
  const std::string path = write_config(
      "period-check.json", R"({"loop":{"period_us":20000},"estimator":{"velocity_cutoff_hz":10},)"
                           R"("controller":{"name":"afhinf-nominal",)"
                           R"("settings":{"design":"paper"}}})");
  const Outcome r = run_rigdrived({"--check-config", path});
  EXPECT_EQ(r.code, 2) << r.out;
  for (const char* part :
       {"controller: settings", "T = 20 ms", "spectral radius", "holds up to T ="}) {
    EXPECT_NE(r.out.find(part), std::string::npos) << part << " in " << r.out;
  }
  // The same law designed for the period passes.
  const std::string ok = write_config(
      "period-ok.json", R"({"loop":{"period_us":20000},"estimator":{"velocity_cutoff_hz":10},)"
                        R"("controller":{"name":"afhinf-nominal"}})");
  const Outcome good = run_rigdrived({"--check-config", ok});
  EXPECT_EQ(good.code, 0) << good.out;
  EXPECT_NE(good.out.find("holds: spectral radius"), std::string::npos) << good.out;
  // An unchecked design is never accepted by the daemon.
  const std::string unchecked =
      write_config("period-unchecked.json",
                   R"({"controller":{"name":"afhinf-nominal","settings":{"loop_check":false}}})");
  const Outcome u = run_rigdrived({"--check-config", unchecked});
  EXPECT_EQ(u.code, 2) << u.out;
  EXPECT_NE(u.out.find("loop_check"), std::string::npos) << u.out;
}

// Hostile configs: the loader's exception paths, duplicate keys and the start-time checks, through
// the real binary. Each must exit 2 (not 134 from an uncaught exception) naming the key or file.
TEST(RigdrivedCli, HostileConfigsExit2NamingTheProblem) {
  struct Case {
    std::string text, expect;
  };
  const Case cases[] = {
      {R"({"loop":{"period_us":1e400}})", "loop.period_us: number out of range"},
      {R"({"loop":{"period_us":18446744073709551615}})", "loop.period_us: out of range"},
      {R"({"loop":{"period_us":1000},"loop":{"period_us":2000}})", "loop: duplicate key"},
      {R"({"bus":{"drive_node":16,"drive_node":17}})", "bus.drive_node: duplicate key"},
      {R"({"bus":{"interface":"averyveryverylongname"}})", "bus.interface"},
      {R"({"bus":{"interface":"can/0"}})", "bus.interface"},
      {R"({"bus":{"drive_node":1}})", "bus.drive_node"},
      {R"({"status":{"socket":"/)" + std::string(200, 'x') + "\"}}", "status.socket"},
      {"\xff", "not valid JSON"},
      {"", "not valid JSON"},
  };
  int i = 0;
  for (const auto& c : cases) {
    const std::string path = write_config("hostile" + std::to_string(i++) + ".json", c.text);
    const Outcome r = run_rigdrived({"--check-config", path});
    EXPECT_EQ(r.code, 2) << c.text << "\n" << r.out;
    EXPECT_NE(r.out.find(c.expect), std::string::npos) << c.text << "\n" << r.out;
    EXPECT_EQ(r.out.find("terminate"), std::string::npos) << r.out;
  }
}

TEST(RigdrivedCli, CheckConfigRefusesWhatTheStartWouldRefuse) {
  // Overrides go through the same checks as the file.
  Outcome r =
      run_rigdrived({"--check-config", RIGDRIVE_EXAMPLE_CONFIG, "--bus", "vcan0123456789abc"});
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("bus.interface"), std::string::npos) << r.out;
  r = run_rigdrived(
      {"--check-config", RIGDRIVE_EXAMPLE_CONFIG, "--socket", "/" + std::string(150, 's')});
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("status.socket"), std::string::npos) << r.out;
  // A directory or an endless file is not a config file.
  r = run_rigdrived({"--check-config", ::testing::TempDir()});
  EXPECT_EQ(r.code, 2) << r.out;
  r = run_rigdrived({"--check-config", "/dev/zero"});
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("larger than"), std::string::npos) << r.out;
  // A name that is not UTF-8 is still printed (replaced), not a crash.
  r = run_rigdrived({"--check-config", RIGDRIVE_EXAMPLE_CONFIG, "--state-dir", "/tmp/\xff\xfe"});
  EXPECT_EQ(r.code, 0) << r.out;
}
