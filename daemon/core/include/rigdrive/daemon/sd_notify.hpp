// The service manager's side channels, without libsystemd: sd_notify(3)'s datagram protocol
// (READY=1, WATCHDOG=1, STATUS=..., STOPPING=1 to $NOTIFY_SOCKET), the watchdog interval of
// sd_watchdog_enabled(3) ($WATCHDOG_USEC, for this process if $WATCHDOG_PID says so) and the
// "<N>" priority prefix journald reads on a service's stderr (sd-daemon(3), SyslogLevelPrefix=).
// Both interfaces are documented as stable by systemd. libsystemd for these three calls pulled
// libgcrypt, libzstd, liblz4, liblzma and libcap into the process: 3.6 MB of text that
// mlockall keeps resident (docs/performance.md §3).
#pragma once

#include <sys/socket.h>
#include <sys/types.h>
#include <sys/un.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace rigdrive::daemon {

class ServiceNotifier {
 public:
  // From $NOTIFY_SOCKET (a path, or "@name" for the abstract namespace); disabled if unset.
  static ServiceNotifier from_environment();
  // For a socket path given directly (tests); an empty path disables.
  explicit ServiceNotifier(std::string_view socket_path);
  ~ServiceNotifier();
  ServiceNotifier(ServiceNotifier&& other) noexcept;
  ServiceNotifier& operator=(ServiceNotifier&&) = delete;
  ServiceNotifier(const ServiceNotifier&) = delete;
  ServiceNotifier& operator=(const ServiceNotifier&) = delete;

  [[nodiscard]] bool enabled() const noexcept { return fd_ >= 0; }
  // One datagram, newline-separated assignments ("READY=1", "STATUS=..."). Never blocks;
  // false if disabled or the manager did not take it (the caller carries on either way).
  bool notify(std::string_view state) const noexcept;
  // The last error of the set-up, for a log line ("" if none or disabled on purpose).
  [[nodiscard]] const std::string& setup_error() const noexcept { return setup_error_; }

 private:
  int fd_ = -1;
  sockaddr_un addr_{};
  socklen_t addr_len_ = 0;
  std::string setup_error_;
};

// sd_watchdog_enabled(3): the interval in µs if WATCHDOG_USEC is a positive integer and
// WATCHDOG_PID is unset or equals self_pid; nullopt otherwise (a malformed value included).
[[nodiscard]] std::optional<uint64_t> watchdog_usec_from(const char* usec, const char* pid,
                                                         pid_t self_pid) noexcept;
[[nodiscard]] std::optional<uint64_t> watchdog_usec_from_environment() noexcept;

// The syslog priority journald assigns to a line prefixed "<N>": spdlog's levels trace..critical
// (0..5) to debug(7), debug(7), info(6), warning(4), err(3), crit(2); off and beyond: notice(5).
[[nodiscard]] int syslog_priority_of_spdlog_level(int level) noexcept;

}  // namespace rigdrive::daemon
