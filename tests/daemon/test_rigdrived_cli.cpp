// rigdrived's command line and config handling as a process: bad input → one message naming
// the problem and exit code 2 before anything starts; --check-config prints the effective config.
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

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
  // --check-config designs the loop at the period and searches the period it holds up to: 12 s
  // under ASan at -O1 on an idle 2-core VM, over 20 s when loaded. A hang still ends the test.
  const auto rc = c.wait_for(90000);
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
  for (const char* part : {"T = 2.5 ms", "spectral radius", "gain margin", "phase margin",
                           "holds at every period up to T ="}) {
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
  for (const char* part : {"controller: settings", "T = 20 ms", "spectral radius",
                           "holds at every period up to T ="}) {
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

// A rig without a stator encoder (bus.signals encoder "none"): a law that uses theta is refused
// naming it and the laws that run on the drive's feedback alone; pid, which acts on alpha-dot, is
// accepted.
TEST(RigdrivedCli, ARigWithoutAStatorEncoderRunsOnlyTheLawsThatNeedNoTheta) {
  const std::string bad = write_config(
      "no-encoder-afhinf.json",
      R"({"bus":{"signals":{"encoder":"none"}},"controller":{"name":"afhinf-nominal"}})");
  const Outcome r = run_rigdrived({"--check-config", bad});
  EXPECT_EQ(r.code, 2) << r.out;
  for (const char* part :
       {"controller: name: afhinf-nominal uses the bit end's angle and rate (theta, theta-dot)",
        "maps no stator encoder", "run: none, pid, pid-softspeed"}) {
    EXPECT_NE(r.out.find(part), std::string::npos) << part << " in " << r.out;
  }
  for (const char* law : {"afhinf-nominal-torsion", "pid-whirl"}) {
    const std::string p = write_config(
        std::string("no-encoder-") + law + ".json",
        std::string(R"({"bus":{"signals":{"encoder":"none"}},"controller":{"name":")") + law +
            R"("}})");
    const Outcome o = run_rigdrived({"--check-config", p});
    EXPECT_EQ(o.code, 2) << law << ": " << o.out;
  }
  const std::string ok =
      write_config("no-encoder-pid.json",
                   R"({"bus":{"signals":{"encoder":"none"}},"controller":{"name":"pid"}})");
  const Outcome good = run_rigdrived({"--check-config", ok});
  EXPECT_EQ(good.code, 0) << good.out;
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

// As systemd starts it (no --foreground, JOURNAL_STREAM and NOTIFY_SOCKET set): READY=1 and a
// STATUS= line reach the notify socket, and every log line on stderr carries its journal
// priority ("<6>" info, "<4>" warning, "<3>" error).
TEST(RigdrivedCli, UnderSystemdItNotifiesAndLogsWithJournalPriorities) {
  const std::string dir = ::testing::TempDir() + "/rigdrived-svc-" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string notify_path = dir + "/notify";
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, notify_path.c_str(), sizeof(a.sun_path) - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << std::strerror(errno);
  const std::string cfg = write_config("svc.json", R"({"bus": {"interface": "sim"},
    "loop": {"period_us": 1000}, "controller": {"name": "pid"}, "rt": {"lock_memory": false},
    "faults": {"overrun_limit": 1000000},
    "persistence": {"state_dir": ")" + dir + R"(/state", "save_interval_s": 0},
    "status": {"socket": ")" + dir + R"(/rigdrive.sock"}})");
  ::setenv("NOTIFY_SOCKET", notify_path.c_str(), 1);
  ::setenv("JOURNAL_STREAM", "8:12345", 1);
  const Outcome r = run_rigdrived({"--config", cfg, "--armed", "--latency-test", "2500"});
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("JOURNAL_STREAM");
  EXPECT_EQ(r.code, 0) << r.out;  // a loaded host's overruns must not fault: limit set high
  std::vector<std::string> got;
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 0) != 1) break;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    got.emplace_back(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  ASSERT_FALSE(got.empty()) << r.out;
  EXPECT_EQ(got.front(), "READY=1");
  const bool status_seen = std::any_of(got.begin(), got.end(), [](const std::string& m) {
    return m.rfind("STATUS=", 0) == 0 && m.find("RUNNING") != std::string::npos;
  });
  EXPECT_TRUE(status_seen) << got.size() << " datagrams, last: " << got.back();
  std::istringstream lines(r.out);
  int n_lines = 0;
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line[0] == '{') continue;  // the --latency-test report (stdout)
    ++n_lines;
    ASSERT_TRUE(line.size() > 3 && line[0] == '<' && line[2] == '>' && line[1] >= '2' &&
                line[1] <= '7')
        << "no journal priority: " << line;
    if (line.find("rigdrived starting") != std::string::npos) {
      EXPECT_EQ(line.substr(0, 3), "<6>");
    }
  }
  EXPECT_GT(n_lines, 2) << r.out;
  std::filesystem::remove_all(dir);
}
