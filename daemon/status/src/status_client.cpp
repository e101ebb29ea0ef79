#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <rigdrive/daemon/status_client.hpp>

namespace rigdrive::daemon {
namespace {

using Kind = StatusClientError::Kind;
using Clock = std::chrono::steady_clock;

int remaining_ms(Clock::time_point deadline) {
  auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - Clock::now()).count();
  return left < 0 ? 0 : static_cast<int>(left);
}

}  // namespace

StatusClient::StatusClient(const std::string& socket_path) : path_(socket_path) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path_.empty() || path_.size() >= sizeof(addr.sun_path)) {
    throw StatusClientError(Kind::kConnect,
                            "cannot connect to " + path_ + ": path empty or too long");
  }
  std::memcpy(addr.sun_path, path_.data(), path_.size());
  fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) {
    throw StatusClientError(Kind::kConnect, std::string("socket(): ") + std::strerror(errno));
  }
  if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
    int err = errno;
    ::close(fd_);
    fd_ = -1;
    std::string hint = (err == ENOENT || err == ECONNREFUSED) ? " (is rigdrived running?)"
                       : err == EACCES                        ? " (need root or the control group)"
                                                              : "";
    throw StatusClientError(Kind::kConnect,
                            "cannot connect to " + path_ + ": " + std::strerror(err) + hint);
  }
}

StatusClient::~StatusClient() {
  if (fd_ >= 0) ::close(fd_);
}

void StatusClient::send_line(std::string_view line, int timeout_ms) {
  std::string data(line);
  data.push_back('\n');
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  std::size_t off = 0;
  while (off < data.size()) {
    pollfd p{fd_, POLLOUT, 0};
    int n = ::poll(&p, 1, remaining_ms(deadline));
    if (n < 0 && errno == EINTR) continue;
    if (n == 0) throw StatusClientError(Kind::kTimeout, "timed out sending to " + path_);
    ssize_t w = ::send(fd_, data.data() + off, data.size() - off, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (w < 0) {
      if (errno == EAGAIN || errno == EINTR) continue;
      throw StatusClientError(Kind::kIo,
                              "sending to " + path_ + " failed: " + std::strerror(errno));
    }
    off += static_cast<std::size_t>(w);
  }
}

std::optional<std::string> StatusClient::read_line(int timeout_ms) {
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    std::size_t nl = buf_.find('\n');
    if (nl != std::string::npos) {
      std::string line = buf_.substr(0, nl);
      buf_.erase(0, nl + 1);
      return line;
    }
    pollfd p{fd_, POLLIN, 0};
    int n = ::poll(&p, 1, remaining_ms(deadline));
    if (n < 0 && errno == EINTR) continue;
    if (n == 0) return std::nullopt;
    char chunk[8192];
    ssize_t r = ::recv(fd_, chunk, sizeof(chunk), MSG_DONTWAIT);
    if (r > 0) {
      buf_.append(chunk, static_cast<std::size_t>(r));
    } else if (r == 0) {
      throw StatusClientError(Kind::kIo, "connection to " + path_ + " closed by the daemon");
    } else if (errno != EAGAIN && errno != EINTR) {
      throw StatusClientError(Kind::kIo,
                              "reading from " + path_ + " failed: " + std::strerror(errno));
    }
  }
}

nlohmann::json StatusClient::call(std::string_view method, const nlohmann::json& params,
                                  int timeout_ms) {
  const long long id = next_id_++;
  nlohmann::json req{{"id", id}, {"method", method}};
  if (!params.is_null()) req["params"] = params;
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  send_line(req.dump(), timeout_ms);
  for (;;) {
    auto line = read_line(remaining_ms(deadline));
    if (!line) {
      throw StatusClientError(Kind::kTimeout, "no reply from " + path_ + " to '" +
                                                  std::string(method) + "' within " +
                                                  std::to_string(timeout_ms) + " ms");
    }
    auto reply = nlohmann::json::parse(*line, nullptr, false);
    if (reply.is_discarded() || !reply.is_object()) {
      throw StatusClientError(Kind::kProtocol, "daemon sent a line that is not a JSON object");
    }
    // An id-less error (line too long, too many clients) is meant for us too.
    if (reply.contains("error") && reply.value("id", nlohmann::json()).is_null()) return reply;
    if (reply.value("id", nlohmann::json()) == nlohmann::json(id)) return reply;
  }
}

}  // namespace rigdrive::daemon
