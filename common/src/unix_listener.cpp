#include "rigdrive/common/unix_listener.hpp"

#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace rigdrive::common {

namespace {
std::string errno_text(const char* what, int err) {
  return std::string(what) + ": " + std::strerror(err);
}

// Removes a stale socket file at addr's path; nullopt when the path is free afterwards.
std::optional<std::string> clear_path(const sockaddr_un& addr, bool& removed) {
  const char* path = addr.sun_path;
  struct stat st {};
  if (::lstat(path, &st) != 0) {
    if (errno == ENOENT) return std::nullopt;
    return errno_text("cannot stat", errno);
  }
  if (!S_ISSOCK(st.st_mode))
    return std::string("exists and is not a socket; refusing to remove it");
  // A socket somebody still listens on belongs to a running process: do not steal it.
  const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (probe < 0) return errno_text("socket()", errno);
  const int rc = ::connect(probe, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr));
  const int err = errno;
  ::close(probe);
  if (rc == 0 || err == EAGAIN) return std::string("another process is listening on it");
  // Only "refused" proves nobody listens; anything else (EACCES, ...) leaves it alone.
  if (err != ECONNREFUSED && err != ENOENT) {
    return errno_text("cannot tell whether the socket is stale", err);
  }
  if (::unlink(path) != 0 && errno != ENOENT)
    return errno_text("cannot remove stale socket", errno);
  removed = true;
  return std::nullopt;
}
}  // namespace

std::size_t max_unix_socket_path() noexcept {
  return sizeof(sockaddr_un::sun_path) - 1;
}

std::optional<std::string> UnixListener::listen(const std::string& path, int backlog,
                                                const Prepare& prepare, bool* removed_stale) {
  if (fd_ >= 0) return std::string("already listening");
  if (path.empty() || path.size() > max_unix_socket_path()) {
    return "path is empty or longer than " + std::to_string(max_unix_socket_path()) + " bytes";
  }
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.data(), path.size());
  bool removed = false;
  if (auto err = clear_path(addr, removed)) return err;
  if (removed_stale != nullptr) *removed_stale = removed;
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return errno_text("socket()", errno);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
    const int err = errno;
    ::close(fd);
    return errno_text("bind()", err);
  }
  fd_ = fd;  // bound: the file is ours from here on, close() removes it
  path_ = path;
  if (prepare) {
    if (auto err = prepare(path)) {
      close();
      return err;
    }
  }
  if (::listen(fd, backlog) != 0) {
    const int err = errno;
    close();
    return errno_text("listen()", err);
  }
  return std::nullopt;
}

int UnixListener::accept() noexcept {
  if (fd_ < 0) return -1;
  return ::accept4(fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
}

void UnixListener::close() noexcept {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(path_.c_str());
  fd_ = -1;
  path_.clear();
}

}  // namespace rigdrive::common
