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
