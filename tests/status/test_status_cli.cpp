// The built `rigdrive` binary end to end against a real test server.
#include <fcntl.h>
#include <sys/wait.h>

#include <fstream>
#include <sstream>

#include "status_test_util.hpp"

namespace rigdrive::daemon::test {
namespace {

struct CliRun {
  int exit_code = -1;
  std::string out;
  std::string err;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs the CLI with stdout/stderr to files (no pipe deadlock); killed after 20 s.
CliRun run_cli(const TempDir& dir, std::vector<std::string> args) {
  const std::string out = dir.path() + "/out", err = dir.path() + "/err";
  std::vector<char*> argv;
  std::string exe = RIGDRIVE_CLI_PATH;
  argv.push_back(exe.data());
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = ::fork();
  if (pid == 0) {
    int o = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    int e = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    ::dup2(o, 1);
    ::dup2(e, 2);
    ::unsetenv("RIGDRIVE_SOCKET");
    ::alarm(20);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  CliRun r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

class CliTest : public ServerFixture {
 protected:
  CliRun cli(std::vector<std::string> args) { return run_cli(tmp_, std::move(args)); }
  TempDir tmp_;
};

TEST_F(CliTest, StatusIsReadableByDefault) {
  auto r = cli({"status", "--socket", path_});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("state:", 0), 0u) << r.out;
  EXPECT_NE(r.out.find("RUNNING"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("‖Θ_f‖"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("timing:\n"), std::string::npos) << r.out;
}

TEST_F(CliTest, StatusJsonIsTheRawReply) {
  auto r = cli({"status", "--json", "--socket", path_});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = json::parse(r.out);
  EXPECT_EQ(j["result"]["state"], "RUNNING");
  EXPECT_TRUE(j.contains("id"));
}

TEST_F(CliTest, ControlCommandsReachTheHandlerAndDaemonErrorsExitNonZero) {
  auto arm = cli({"arm", "--socket", path_});
  EXPECT_EQ(arm.exit_code, 0) << arm.err;
  auto reset = cli({"reset", "--socket", path_});
  EXPECT_EQ(reset.exit_code, 3);
  EXPECT_NE(reset.err.find("fault cause still present"), std::string::npos) << reset.err;
  EXPECT_EQ(calls(), (std::vector<std::string>{"arm", "reset"}));
}

TEST_F(CliTest, ConfigIsRendered) {
  auto r = cli({"config", "--socket", path_});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("vcan0"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("period [us]"), std::string::npos) << r.out;
}

TEST_F(CliTest, WatchReadablePrintsFrames) {
  auto r = cli({"watch", "--rate", "20", "--count", "2", "--socket", path_});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::size_t frames = 0;
  for (std::size_t p = r.out.find("state:"); p != std::string::npos;
       p = r.out.find("state:", p + 1)) {
    ++frames;
  }
  EXPECT_EQ(frames, 2u) << r.out;
}

TEST_F(CliTest, WatchJsonPrintsTheRequestedNumberOfUpdates) {
  auto r = cli({"watch", "--json", "--rate", "20", "--count", "3", "--socket", path_});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream lines(r.out);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    auto j = json::parse(line);
    EXPECT_EQ(j["method"], "status");
    EXPECT_EQ(j["params"]["state"], "RUNNING");
    ++n;
  }
  EXPECT_EQ(n, 3);
}

TEST_F(CliTest, WatchWithRateTheDaemonRefusesFails) {
  auto r = cli({"watch", "--rate", "100000", "--count", "1", "--socket", path_});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("rate_hz"), std::string::npos) << r.err;
}

TEST_F(CliTest, SdoReadAndWriteSendTypedParamsAndPrintOneLine) {
  auto r = cli({"sdo", "read", "drive", "0x6060", "0", "--socket", path_});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "drive (node 0x10) 0x6060sub0 (Modes of operation) = 10 [INTEGER8: 0A]\n");
  EXPECT_EQ(last_params(), (json{{"node", "drive"}, {"index", 0x6060}, {"sub", 0}}));
  // A negative value is a value, not an option; ids and hex are sent as numbers.
  r = cli({"sdo", "write", "16", "0x60C2", "0x02", "-3", "--type", "i8", "--socket", path_});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out,
            "drive (node 0x10) 0x6060sub0 (Modes of operation) := -3 [INTEGER8: FD] "
            "written\n");
  EXPECT_EQ(last_params(),
            (json{{"node", 16}, {"index", 0x60C2}, {"sub", 2}, {"type", "i8"}, {"value", "-3"}}));
  r = cli({"sdo", "read", "drive", "0x6060", "0", "--json", "--socket", path_});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out)["result"]["value"], 10);
  EXPECT_EQ(calls(), (std::vector<std::string>{"sdo_read", "sdo_write", "sdo_read"}));
}

TEST_F(CliTest, SdoAbortExits3AndBadParamsFromTheDaemonExit2) {
  auto r = cli({"sdo", "read", "drive", "0x1234", "0", "--socket", path_});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("0x06020000 (object does not exist in the object dictionary)"),
            std::string::npos)
      << r.err;
  r = cli({"sdo", "write", "encoder", "0x1017", "0", "300", "--socket", path_});
  EXPECT_EQ(r.exit_code, 2) << "the daemon found the value bad (it knows the type)";
  EXPECT_NE(r.err.find("value '300' does not fit u8"), std::string::npos) << r.err;
}

TEST(CliStandalone, SdoBadArgumentsNameTheProblemAndExit2WithoutConnecting) {
  TempDir dir;
  const std::string nowhere = dir.path() + "/nobody.sock";  // never reached
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases{
      {{"sdo"}, "sdo: expected 'read' or 'write'"},
      {{"sdo", "peek", "drive", "1", "0"}, "sdo: expected 'read' or 'write', got 'peek'"},
      {{"sdo", "read", "drive", "0x6060"}, "sdo read: expected NODE INDEX SUB, got 2 argument(s)"},
      {{"sdo", "read", "drive", "0x6060", "0", "1"},
       "sdo read: expected NODE INDEX SUB, got 4 argument(s)"},
      {{"sdo", "write", "drive", "0x6060", "0"},
       "sdo write: expected NODE INDEX SUB VALUE, got 3 argument(s)"},
      {{"sdo", "read", "motor", "0x6060", "0"}, "sdo: node must be drive, encoder, displacement"},
      {{"sdo", "read", "200", "0x6060", "0"}, "sdo: node must be drive, encoder, displacement"},
      {{"sdo", "read", "drive", "0x10000", "0"},
       "sdo: INDEX must be 0..65535 (decimal or 0x hex), got '0x10000'"},
      {{"sdo", "read", "drive", "0x6060", "256"},
       "sdo: SUB must be 0..255 (decimal or 0x hex), got '256'"},
      {{"sdo", "read", "drive", "0x6060", "0", "--type", "u9"}, "--type must be one of u8, u16"},
      {{"sdo", "write", "drive", "0x6060", "0", "200", "--type", "i8"},
       "sdo: value '200' does not fit i8 (-128..127, or 0x hex)"},
      {{"status", "--type", "u8"}, "--type only applies to sdo"},
  };
  for (const auto& [args, want] : cases) {
    std::vector<std::string> a = args;
    a.insert(a.end(), {"--socket", nowhere});
    auto r = run_cli(dir, a);
    std::string joined;
    for (auto& s : args) joined += s + " ";
    EXPECT_EQ(r.exit_code, 2) << joined << r.err;
    EXPECT_NE(r.err.find("rigdrive: " + want), std::string::npos) << joined << ": " << r.err;
    EXPECT_EQ(r.err.find(nowhere), std::string::npos) << joined << ": it tried to connect";
  }
}

TEST(CliStandalone, CannotConnectNamesThePathAndExits1) {
  TempDir dir;
  const std::string missing = dir.path() + "/nobody-here.sock";
  auto r = run_cli(dir, {"status", "--socket", missing});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(missing), std::string::npos) << r.err;
}

TEST(CliStandalone, BadArgumentsPrintUsageAndExit2) {
  TempDir dir;
  for (std::vector<std::string> args : {std::vector<std::string>{},
                                        {"frobnicate"},
                                        {"status", "--bogus"},
                                        {"status", "--socket"},
                                        {"status", "--timeout", "soon"},
                                        {"watch", "--rate", "-1"},
                                        {"status", "extra"},
                                        {"status", "--count", "2"}}) {
    auto r = run_cli(dir, args);
    std::string joined;
    for (auto& a : args) joined += a + " ";
    EXPECT_EQ(r.exit_code, 2) << joined;
    EXPECT_NE(r.err.find("usage:"), std::string::npos) << joined << ": " << r.err;
  }
  auto help = run_cli(dir, {"--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("usage:"), std::string::npos);
}

}  // namespace
}  // namespace rigdrive::daemon::test
