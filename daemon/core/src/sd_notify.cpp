#include "rigdrive/daemon/sd_notify.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdlib>
#include <cstring>

namespace rigdrive::daemon {

ServiceNotifier ServiceNotifier::from_environment() {
  const char* path = std::getenv("NOTIFY_SOCKET");
  return ServiceNotifier(path == nullptr ? std::string_view{} : std::string_view{path});
}

ServiceNotifier::ServiceNotifier(std::string_view socket_path) {
  if (socket_path.empty()) return;
  // sun_path holds 107 characters and a terminator; an abstract name is "@" + up to 107.
  if (socket_path.size() >= sizeof(addr_.sun_path) ||
      (socket_path[0] != '/' && socket_path[0] != '@')) {
    setup_error_ = "NOTIFY_SOCKET '" + std::string(socket_path) +
                   "' is neither an absolute path nor an abstract name of at most 107 characters";
    return;
  }
  addr_.sun_family = AF_UNIX;
  std::memcpy(addr_.sun_path, socket_path.data(), socket_path.size());
  if (socket_path[0] == '@') addr_.sun_path[0] = '\0';  // abstract: no terminator counted
  addr_len_ = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + socket_path.size() +
                                     (socket_path[0] == '@' ? 0 : 1));
  fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd_ < 0) setup_error_ = std::string("notify socket: ") + std::strerror(errno);
}

ServiceNotifier::~ServiceNotifier() {
  if (fd_ >= 0) ::close(fd_);
}

ServiceNotifier::ServiceNotifier(ServiceNotifier&& other) noexcept
    : fd_(other.fd_),
      addr_(other.addr_),
      addr_len_(other.addr_len_),
      setup_error_(std::move(other.setup_error_)) {
  other.fd_ = -1;
}

bool ServiceNotifier::notify(std::string_view state) const noexcept {
  if (fd_ < 0) return false;
  const ssize_t n = ::sendto(fd_, state.data(), state.size(), MSG_NOSIGNAL,
                             reinterpret_cast<const sockaddr*>(&addr_), addr_len_);
  return n == static_cast<ssize_t>(state.size());
}

namespace {
template <typename T>
std::optional<T> whole_number(const char* s) noexcept {
  if (s == nullptr || *s == '\0') return std::nullopt;
  T v{};
  const char* end = s + std::strlen(s);
  const auto [p, ec] = std::from_chars(s, end, v);
  if (ec != std::errc{} || p != end) return std::nullopt;
  return v;
}
}  // namespace

std::optional<uint64_t> watchdog_usec_from(const char* usec, const char* pid,
                                           pid_t self_pid) noexcept {
  const auto us = whole_number<uint64_t>(usec);
  if (!us || *us == 0) return std::nullopt;
  if (pid != nullptr) {
    const auto p = whole_number<pid_t>(pid);
    if (!p || *p != self_pid) return std::nullopt;  // meant for another process (or garbage)
  }
  return us;
}

std::optional<uint64_t> watchdog_usec_from_environment() noexcept {
  return watchdog_usec_from(std::getenv("WATCHDOG_USEC"), std::getenv("WATCHDOG_PID"), ::getpid());
}

int syslog_priority_of_spdlog_level(int level) noexcept {
  constexpr int kPriority[] = {7, 7, 6, 4, 3, 2};  // trace, debug, info, warn, err, critical
  return level >= 0 && level < 6 ? kPriority[level] : 5;
}

}  // namespace rigdrive::daemon
