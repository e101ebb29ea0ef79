// The status socket server against real sockets: replies, every error class, subscribe,
// slow/oversized/too many clients, stale socket handling, authorisation via SO_PEERCRED.
#include <grp.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <fstream>

#include "status_test_util.hpp"

namespace rigdrive::daemon::test {
namespace {

using StatusServerTest = ServerFixture;

int error_code(const json& reply) {
  return reply.at("error").at("code").get<int>();
}

TEST_F(StatusServerTest, StatusReplyEchoesNumericAndStringIds) {
  RawClient c(path_);
  ASSERT_TRUE(c.connected());
  auto r = c.call({{"id", 41}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["id"], 41);
  EXPECT_EQ((*r)["result"]["state"], "RUNNING");
  r = c.call({{"id", "abc"}, {"method", "status"}, {"params", json::object()}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["id"], "abc");
  EXPECT_TRUE((*r).contains("result"));
  r = c.call({{"id", 3}, {"method", "config"}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["result"]["bus"], "vcan0");
}

TEST_F(StatusServerTest, SocketFileHasConfiguredMode) {
  struct stat st {};
  ASSERT_EQ(::stat(path_.c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777, 0660u);
}

TEST_F(StatusServerTest, MalformedJsonGetsParseErrorAndConnectionStaysUsable) {
  RawClient c(path_);
  ASSERT_TRUE(c.send_raw("{nope\n"));
  auto r = c.read_json();
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kParseError);
  EXPECT_TRUE((*r)["id"].is_null());
  r = c.call({{"id", 2}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["id"], 2);
}

TEST_F(StatusServerTest, InvalidRequestsGetTheirErrorClass) {
  RawClient c(path_);
  struct Case {
    std::string line;
    int code;
    json id;
  };
  const std::vector<Case> cases{
      {"[1,2]", status_error::kInvalidRequest, nullptr},
      {R"({"id":5})", status_error::kInvalidRequest, 5},
      {R"({"id":6,"method":7})", status_error::kInvalidRequest, 6},
      {R"({"id":{"a":1},"method":"status"})", status_error::kInvalidRequest, nullptr},
      {R"({"id":8,"method":"frobnicate"})", status_error::kMethodNotFound, 8},
      {R"({"id":9,"method":"status","params":[1]})", status_error::kInvalidParams, 9},
      {R"({"id":10,"method":"subscribe","params":{"rate_hz":"fast"}})",
       status_error::kInvalidParams, 10},
      {R"({"id":11,"method":"subscribe","params":{"rate_hz":1e6}})", status_error::kInvalidParams,
       11},
      {R"({"id":12,"method":"subscribe","params":{"rate_hz":0}})", status_error::kInvalidParams,
       12},
  };
  for (const auto& k : cases) {
    ASSERT_TRUE(c.send_raw(k.line + "\n"));
    auto r = c.read_json();
    ASSERT_TRUE(r) << k.line;
    ASSERT_TRUE(r->contains("error")) << k.line << " -> " << r->dump();
    EXPECT_EQ(error_code(*r), k.code) << k.line;
    EXPECT_EQ((*r)["id"], k.id) << k.line;
    EXPECT_FALSE((*r)["error"]["message"].get<std::string>().empty());
  }
  auto r = c.call({{"id", 13}, {"method", "frobnicate"}});
  ASSERT_TRUE(r);
  EXPECT_NE((*r)["error"]["message"].get<std::string>().find("frobnicate"), std::string::npos);
}

TEST_F(StatusServerTest, PartialLinesAcrossWritesAreKeptUntilTheirNewline) {
  RawClient c(path_);
  ASSERT_TRUE(c.send_raw(R"({"id":7,"met)"));
  EXPECT_FALSE(c.read_line(200)) << "no reply before the newline";
  ASSERT_TRUE(c.send_raw(R"(hod":"status"})"));
  ASSERT_TRUE(
      c.send_raw("\r\n\n"
                 R"({"id":8,"method":"status"})"
                 "\n"));
  auto a = c.read_json();
  auto b = c.read_json();
  ASSERT_TRUE(a && b);
  EXPECT_EQ((*a)["id"], 7);
  EXPECT_EQ((*b)["id"], 8);
}

TEST_F(StatusServerTest, OversizedLineWithoutNewlineGetsErrorThenClose) {
  RawClient c(path_);
  c.send_raw(std::string(4000, 'x'));  // max_line_bytes is 1024 in the fixture
  auto r = c.read_json();
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kLineTooLong);
  EXPECT_TRUE(c.wait_eof());
  RawClient d(path_);  // the server itself carries on
  auto s = d.call({{"id", 1}, {"method", "status"}});
  ASSERT_TRUE(s);
  EXPECT_GE((*s)["result"]["n"].get<int>(), 1);
}

TEST_F(StatusServerTest, OversizedTerminatedLineIsRefusedToo) {
  RawClient c(path_);
  c.send_raw(R"({"id":1,"method":"status","params":{"pad":")" + std::string(2000, 'y') + "\"}}\n");
  auto r = c.read_json();
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kLineTooLong);
  EXPECT_TRUE(c.wait_eof());
}

TEST_F(StatusServerTest, ManyClientsAtOnceAllGetTheirOwnReplies) {
  std::vector<std::unique_ptr<RawClient>> cs;
  for (int i = 0; i < 24; ++i) {
    cs.push_back(std::make_unique<RawClient>(path_));
    ASSERT_TRUE(cs.back()->connected());
  }
  for (int i = 0; i < 24; ++i) ASSERT_TRUE(cs[i]->send_json({{"id", i}, {"method", "status"}}));
  for (int i = 0; i < 24; ++i) {
    auto r = cs[i]->read_reply();
    ASSERT_TRUE(r) << i;
    EXPECT_EQ((*r)["id"], i);
  }
}

TEST_F(StatusServerTest, SubscribePushesAtRoughlyTheRateAndUnsubscribeStops) {
  RawClient c(path_);
  auto r = c.call({{"id", 1}, {"method", "subscribe"}, {"params", {{"rate_hz", 20}}}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["result"]["rate_hz"], 20.0);
  int pushes = 0;
  auto end = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  while (std::chrono::steady_clock::now() < end) {
    auto j = c.read_json(200);
    if (j && (*j)["method"] == "status") {
      EXPECT_EQ((*j)["params"]["state"], "RUNNING");
      ++pushes;
    }
  }
  // 20 Hz over 1 s: loose bounds, this is a rate check, not a timing test.
  EXPECT_GE(pushes, 5);
  EXPECT_LE(pushes, 40);
  ASSERT_TRUE(c.send_json({{"id", 2}, {"method", "unsubscribe"}}));
  auto u = c.read_reply();
  ASSERT_TRUE(u);
  EXPECT_EQ((*u)["id"], 2);
  EXPECT_EQ((*u)["result"]["subscribed"], false);
  EXPECT_FALSE(c.read_line(400)) << "a push arrived after the unsubscribe reply";
}

TEST_F(StatusServerTest, ProviderAndHandlerFailuresBecomeErrorReplies) {
  fail_status_at_ = 1;
  RawClient c(path_);
  auto r = c.call({{"id", 1}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kInternalError);
  r = c.call({{"id", 2}, {"method", "reset"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kCommandFailed);
  EXPECT_EQ((*r)["error"]["message"], "fault cause still present");
  r = c.call({{"id", 3}, {"method", "save"}, {"params", {{"explode", true}}}});
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kInternalError);
  r = c.call({{"id", 4}, {"method", "arm"}});  // root: allowed, handler result passed back
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["result"]["done"], "arm");
  EXPECT_EQ(calls(), (std::vector<std::string>{"reset", "save", "arm"}));
}

// --- slow clients -----------------------------------------------------------------------

class SlowClientTest : public ServerFixture {
 protected:
  void configure(StatusServerOptions& opt) override { opt.max_queue_bytes = 64 * 1024; }
  std::string payload() const override { return std::string(16 * 1024, 'p'); }
};

TEST_F(SlowClientTest, SlowSubscriberIsDroppedWhileOthersKeepBeingServed) {
  RawClient slow(path_);
  ASSERT_TRUE(slow.send_json({{"id", 1}, {"method", "subscribe"}, {"params", {{"rate_hz", 50}}}}));
  // Never read from `slow`; a second client keeps asking until the server reports the drop.
  RawClient good(path_);
  std::uint64_t dropped = 0;
  int replies = 0;
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (dropped == 0 && std::chrono::steady_clock::now() < deadline) {
    auto r = good.call({{"id", replies}, {"method", "status"}});
    ASSERT_TRUE(r) << "the good client stopped getting replies";
    ++replies;
    dropped = (*r)["result"]["server"]["dropped_slow"].get<std::uint64_t>();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(dropped, 1u);
  EXPECT_TRUE(slow.wait_eof()) << "the slow client was not disconnected";
  auto r = good.call({{"id", "after"}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["id"], "after");
}

// A client that sends requests but never reads its replies is bounded the same way.
TEST_F(SlowClientTest, ClientThatNeverReadsRepliesIsDropped) {
  RawClient flood(path_);
  std::string burst;
  for (int i = 0; i < 200; ++i)
    burst += R"({"id":1,"method":"status"})"
             "\n";
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  bool send_failed = false;
  while (!send_failed && std::chrono::steady_clock::now() < deadline) {
    pollfd p{flood.fd(), POLLOUT, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    ssize_t n = ::send(flood.fd(), burst.data(), burst.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    send_failed = n < 0 && errno != EAGAIN;
    if (!send_failed && (p.revents & (POLLHUP | POLLERR))) send_failed = true;
  }
  EXPECT_TRUE(send_failed || flood.wait_eof(2000)) << "the flooding client was never dropped";
  RawClient good(path_);
  auto r = good.call({{"id", 1}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_GE((*r)["result"]["server"]["dropped_slow"].get<int>(), 1);
}

// --- limits on connections ----------------------------------------------------------------

class TwoClientsTest : public ServerFixture {
 protected:
  void configure(StatusServerOptions& opt) override { opt.max_clients = 2; }
};

TEST_F(TwoClientsTest, ClientBeyondTheLimitGetsAnErrorAndIsClosed) {
  RawClient a(path_), b(path_);
  ASSERT_TRUE(a.call({{"id", 1}, {"method", "status"}}));
  ASSERT_TRUE(b.call({{"id", 1}, {"method", "status"}}));
  RawClient c(path_);
  auto r = c.read_json();
  ASSERT_TRUE(r);
  EXPECT_EQ(error_code(*r), status_error::kTooManyClients);
  EXPECT_TRUE(c.wait_eof());
  EXPECT_TRUE(a.call({{"id", 2}, {"method", "status"}}));
}

TEST_F(TwoClientsTest, DisconnectedSubscriberFreesItsSlot) {
  {
    RawClient sub(path_);
    ASSERT_TRUE(sub.call({{"id", 1}, {"method", "subscribe"}, {"params", {{"rate_hz", 50}}}}));
    RawClient other(path_);
    ASSERT_TRUE(other.call({{"id", 1}, {"method", "status"}}));
  }  // both disconnect
  // The server notices the hang-ups on its next poll; retry briefly rather than sleep.
  bool served = false;
  for (int attempt = 0; attempt < 50 && !served; ++attempt) {
    RawClient a(path_), b(path_);
    auto ra = a.call({{"id", 1}, {"method", "status"}});
    auto rb = b.call({{"id", 2}, {"method", "status"}});
    served = ra && rb && ra->contains("result") && rb->contains("result");
    if (!served) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(served) << "slots of disconnected clients were never freed";
}

// --- idle connections ----------------------------------------------------------------------

class IdleTest : public ServerFixture {
 protected:
  void configure(StatusServerOptions& opt) override { opt.idle_timeout_ms = 300; }
};

TEST_F(IdleTest, SilentClientIsClosedSubscriberIsNot) {
  RawClient silent(path_);
  RawClient sub(path_);
  ASSERT_TRUE(sub.call({{"id", 1}, {"method", "subscribe"}, {"params", {{"rate_hz", 10}}}}));
  EXPECT_TRUE(silent.wait_eof(10000)) << "idle client never closed";
  // The subscriber outlives the idle timeout and keeps receiving pushes.
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  auto r = sub.call({{"id", 2}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_EQ((*r)["id"], 2);
  EXPECT_GE((*r)["result"]["n"].get<int>(), 3);
}

TEST(LookupGroupId, KnownAndUnknownGroups) {
  std::string err;
  EXPECT_EQ(lookup_group_id("root", &err), gid_t{0});
  EXPECT_FALSE(lookup_group_id("no-such-group-rigdrive", &err));
  EXPECT_NE(err.find("no-such-group-rigdrive"), std::string::npos) << err;
}

// --- authorisation ------------------------------------------------------------------------

constexpr gid_t kControlGid = 54321;
constexpr uid_t kNobody = 65534;

class AuthTest : public ServerFixture {
 protected:
  void configure(StatusServerOptions& opt) override {
    opt.socket_mode = 0666;              // let the unprivileged child connect at all
    ::chmod(dir_.path().c_str(), 0711);  // ... and reach the socket in the 0700 temp dir
    opt.control_gid = kControlGid;
  }

  // Runs a child as uid/gid nobody (with the given supplementary groups) that sends `arm`
  // and exits with 0 if it got a result, 1 if permission denied, 3 on anything else.
  int arm_as_nobody(std::vector<gid_t> groups, gid_t gid = kNobody) {
    const std::string req = R"({"id":1,"method":"arm"})"
                            "\n";
    const std::string denied = std::to_string(status_error::kPermissionDenied);
    pid_t pid = ::fork();
    if (pid == 0) {
      if (::setgroups(groups.size(), groups.data()) != 0 || ::setgid(gid) != 0 ||
          ::setuid(kNobody) != 0) {
        ::_exit(4);
      }
      int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
      sockaddr_un a{};
      a.sun_family = AF_UNIX;
      std::strncpy(a.sun_path, path_.c_str(), sizeof(a.sun_path) - 1);
      if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) ::_exit(5);
      if (::write(fd, req.data(), req.size()) != static_cast<ssize_t>(req.size())) ::_exit(6);
      char buf[4096];
      std::size_t got = 0;
      while (got < sizeof(buf) - 1) {
        ssize_t n = ::read(fd, buf + got, sizeof(buf) - 1 - got);
        if (n <= 0) break;
        got += static_cast<std::size_t>(n);
        if (std::memchr(buf, '\n', got)) break;
      }
      buf[got] = '\0';
      if (std::strstr(buf, "\"result\"")) ::_exit(0);
      if (std::strstr(buf, denied.c_str())) ::_exit(1);
      ::_exit(3);
    }
    int status = 0;
    ::waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 100;
  }
};

TEST_F(AuthTest, PeerOutsideTheControlGroupIsRefusedBeforeTheHandler) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to run a child as another uid";
  EXPECT_EQ(arm_as_nobody({}), 1);
  EXPECT_TRUE(calls().empty()) << "the handler ran for an unauthorised peer";
}

TEST_F(AuthTest, SupplementaryOrPrimaryControlGroupIsAllowed) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to run a child as another uid";
  EXPECT_EQ(arm_as_nobody({kControlGid}), 0);
  EXPECT_EQ(arm_as_nobody({}, kControlGid), 0);
  EXPECT_EQ(calls(), (std::vector<std::string>{"arm", "arm"}));
}

TEST_F(AuthTest, ReadOnlyMethodsNeedNoGroup) {
  RawClient c(path_);
  auto r = c.call({{"id", 1}, {"method", "status"}});
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->contains("result"));
}

// --- socket file handling -------------------------------------------------------------------

TEST(StatusServerStart, StaleSocketFileIsReplaced) {
  TempDir dir;
  const std::string path = dir.path() + "/s.sock";
  {
    int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof(a.sun_path) - 1);
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    ::close(fd);  // leaves the file behind, like a crashed daemon
  }
  StatusServerOptions opt;
  opt.socket_path = path;
  StatusServer s(opt);
  EXPECT_NO_THROW(s.start());
  RawClient c(path);
  EXPECT_TRUE(c.connected());
}

TEST(StatusServerStart, RegularFileAtThePathIsNotRemoved) {
  TempDir dir;
  const std::string path = dir.path() + "/s.sock";
  std::ofstream(path) << "precious";
  StatusServerOptions opt;
  opt.socket_path = path;
  StatusServer s(opt);
  try {
    s.start();
    FAIL() << "start() accepted a regular file";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_TRUE(std::filesystem::is_regular_file(path));
}

TEST(StatusServerStart, LiveSocketOfAnotherServerIsNotStolen) {
  TempDir dir;
  StatusServerOptions opt;
  opt.socket_path = dir.path() + "/s.sock";
  StatusServer first(opt);
  first.start();
  StatusServer second(opt);
  EXPECT_THROW(second.start(), std::runtime_error);
}

TEST(StatusServerStart, MissingDirectoryAndOverlongPathAreClearErrors) {
  StatusServerOptions opt;
  opt.socket_path = "/nonexistent-dir-rigdrive/s.sock";
  StatusServer a(opt);
  EXPECT_THROW(a.start(), std::runtime_error);
  opt.socket_path = "/tmp/" + std::string(200, 'z');
  StatusServer b(opt);
  EXPECT_THROW(b.start(), std::runtime_error);
}

TEST(StatusServerStart, DestructorRemovesTheSocketFile) {
  TempDir dir;
  StatusServerOptions opt;
  opt.socket_path = dir.path() + "/s.sock";
  {
    StatusServer s(opt);
    s.start();
    EXPECT_TRUE(std::filesystem::exists(opt.socket_path));
  }
  EXPECT_FALSE(std::filesystem::exists(opt.socket_path));
}

}  // namespace
}  // namespace rigdrive::daemon::test
