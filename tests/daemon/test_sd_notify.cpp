// The sd_notify(3) datagrams reach a socket bound where NOTIFY_SOCKET says (path and abstract
// name), the watchdog interval follows sd_watchdog_enabled(3)'s rules, and the journal prefix
// maps spdlog's levels to syslog priorities.
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include "rigdrive/daemon/sd_notify.hpp"

namespace rd = rigdrive::daemon;

namespace {
// A datagram socket bound at `name` ("/path" or "@abstract"), as the service manager has.
class ManagerSocket {
 public:
  explicit ManagerSocket(const std::string& name) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::memcpy(a.sun_path, name.data(), name.size());
    socklen_t len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + name.size());
    if (name[0] == '@') {
      a.sun_path[0] = '\0';
    } else {
      ++len;
    }
    bound_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&a), len) == 0;
  }
  ~ManagerSocket() { ::close(fd_); }
  ManagerSocket(const ManagerSocket&) = delete;
  ManagerSocket& operator=(const ManagerSocket&) = delete;
  [[nodiscard]] bool bound() const { return bound_; }
  std::string receive() {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, 2000) != 1) return "<nothing within 2 s>";
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    return n < 0 ? "<recv failed>" : std::string(buf, static_cast<std::size_t>(n));
  }

 private:
  int fd_ = -1;
  bool bound_ = false;
};
}  // namespace

TEST(ServiceNotifier, DatagramsReachAPathSocket) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("rigdrive-notify-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "notify").string();
  ManagerSocket manager(path);
  ASSERT_TRUE(manager.bound());
  const rd::ServiceNotifier n(path);
  ASSERT_TRUE(n.enabled()) << n.setup_error();
  EXPECT_TRUE(n.notify("READY=1"));
  EXPECT_EQ(manager.receive(), "READY=1");
  EXPECT_TRUE(n.notify("STATUS=RUNNING cycle 12\nWATCHDOG=1"));
  EXPECT_EQ(manager.receive(), "STATUS=RUNNING cycle 12\nWATCHDOG=1");
  std::filesystem::remove_all(dir);
}

TEST(ServiceNotifier, AbstractNamesAndTheEnvironment) {
  const std::string name = "@rigdrive-notify-test-" + std::to_string(::getpid());
  ManagerSocket manager(name);
  ASSERT_TRUE(manager.bound());
  ASSERT_EQ(::setenv("NOTIFY_SOCKET", name.c_str(), 1), 0);
  const rd::ServiceNotifier n = rd::ServiceNotifier::from_environment();
  ::unsetenv("NOTIFY_SOCKET");
  ASSERT_TRUE(n.enabled()) << n.setup_error();
  EXPECT_TRUE(n.notify("STOPPING=1"));
  EXPECT_EQ(manager.receive(), "STOPPING=1");
}

TEST(ServiceNotifier, DisabledOrBrokenSocketsNeverFailTheCaller) {
  ::unsetenv("NOTIFY_SOCKET");
  const rd::ServiceNotifier none = rd::ServiceNotifier::from_environment();
  EXPECT_FALSE(none.enabled());
  EXPECT_TRUE(none.setup_error().empty());
  EXPECT_FALSE(none.notify("READY=1"));
  const rd::ServiceNotifier relative("run/notify");
  EXPECT_FALSE(relative.enabled());
  EXPECT_NE(relative.setup_error().find("run/notify"), std::string::npos) << relative.setup_error();
  const rd::ServiceNotifier too_long("/" + std::string(200, 'x'));
  EXPECT_FALSE(too_long.enabled());
  // Nobody listening there: notify() reports it and returns.
  const rd::ServiceNotifier nobody("/nonexistent-dir/notify");
  ASSERT_TRUE(nobody.enabled());
  EXPECT_FALSE(nobody.notify("READY=1"));
}

TEST(ServiceNotifier, WatchdogIntervalFollowsSdWatchdogEnabled) {
  EXPECT_EQ(rd::watchdog_usec_from("2000000", nullptr, 42), 2000000u);
  EXPECT_EQ(rd::watchdog_usec_from("2000000", "42", 42), 2000000u);
  EXPECT_EQ(rd::watchdog_usec_from("2000000", "43", 42), std::nullopt) << "another process's";
  EXPECT_EQ(rd::watchdog_usec_from(nullptr, nullptr, 42), std::nullopt);
  EXPECT_EQ(rd::watchdog_usec_from("0", nullptr, 42), std::nullopt);
  EXPECT_EQ(rd::watchdog_usec_from("", nullptr, 42), std::nullopt);
  EXPECT_EQ(rd::watchdog_usec_from("12s", nullptr, 42), std::nullopt);
  EXPECT_EQ(rd::watchdog_usec_from("-5", nullptr, 42), std::nullopt);
  EXPECT_EQ(rd::watchdog_usec_from("99999999999999999999999", nullptr, 42), std::nullopt);
  EXPECT_EQ(rd::watchdog_usec_from("1000", "x", 42), std::nullopt);
}

TEST(JournalPrefix, SpdlogLevelsMapToSyslogPriorities) {
  // sd-daemon.h: SD_DEBUG <7>, SD_INFO <6>, SD_NOTICE <5>, SD_WARNING <4>, SD_ERR <3>, SD_CRIT <2>.
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(0), 7);  // trace
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(1), 7);  // debug
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(2), 6);  // info
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(3), 4);  // warn
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(4), 3);  // err
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(5), 2);  // critical
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(6), 5);
  EXPECT_EQ(rd::syslog_priority_of_spdlog_level(-1), 5);
}
