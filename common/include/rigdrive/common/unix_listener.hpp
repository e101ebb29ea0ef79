// A listening Unix stream socket at a path, with one policy for what is already there: nothing
// -> bind; a socket nobody listens on (a crashed process's) -> removed, then bind; a socket
// somebody listens on -> refused (it belongs to a running process); anything else (a regular
// file, a directory) -> refused, left alone. The socket file is removed again on close. Used by
// rigdrived's status socket and rigdrive-sim's control socket.
#pragma once

#include <cstddef>
#include <functional>
#include <optional>
#include <string>

namespace rigdrive::common {

// sun_path holds at most this many bytes of path (plus the terminating NUL).
[[nodiscard]] std::size_t max_unix_socket_path() noexcept;

class UnixListener {
 public:
  UnixListener() = default;
  ~UnixListener() { close(); }
  UnixListener(const UnixListener&) = delete;
  UnixListener& operator=(const UnixListener&) = delete;

  // Called with the path once the socket file exists and before anyone can connect (mode,
  // owner); an error text aborts listen().
  using Prepare = std::function<std::optional<std::string>(const std::string& path)>;
  // Binds and listens (non-blocking, close-on-exec). nullopt on success, else what is wrong,
  // without the path ("another process is listening on it", "bind(): Permission denied", ...).
  // *removed_stale (if given) tells whether a stale socket file was removed first.
  [[nodiscard]] std::optional<std::string> listen(const std::string& path, int backlog,
                                                  const Prepare& prepare = {},
                                                  bool* removed_stale = nullptr);
  // One pending connection, non-blocking and close-on-exec; -1 when there is none.
  [[nodiscard]] int accept() noexcept;
  [[nodiscard]] int fd() const noexcept { return fd_; }
  [[nodiscard]] bool listening() const noexcept { return fd_ >= 0; }
  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  // Stops listening and removes the socket file (idempotent).
  void close() noexcept;

 private:
  int fd_ = -1;
  std::string path_;
};

}  // namespace rigdrive::common
