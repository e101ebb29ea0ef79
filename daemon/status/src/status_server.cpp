#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <spdlog/spdlog.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <rigdrive/daemon/status_server.hpp>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include "rigdrive/common/unix_listener.hpp"

namespace rigdrive::daemon {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr std::size_t kReadChunk = 16 * 1024;
constexpr int kMaxAcceptsPerPoll = 64;
constexpr std::chrono::milliseconds kClosingGrace{1000};

std::string errno_text(int err) {
  return std::strerror(err);
}

// Supplementary groups of the peer: SO_PEERGROUPS (captured at connect, race-free) first,
// /proc/<pid>/status as the fallback for older kernels.
std::vector<gid_t> peer_groups(int fd, pid_t pid) {
  std::vector<gid_t> groups(64);
  socklen_t len = static_cast<socklen_t>(groups.size() * sizeof(gid_t));
  if (getsockopt(fd, SOL_SOCKET, SO_PEERGROUPS, groups.data(), &len) == 0) {
    groups.resize(len / sizeof(gid_t));
    return groups;
  }
  if (errno == ERANGE && len / sizeof(gid_t) <= 65536) {
    groups.resize(len / sizeof(gid_t));
    if (getsockopt(fd, SOL_SOCKET, SO_PEERGROUPS, groups.data(), &len) == 0) {
      groups.resize(len / sizeof(gid_t));
      return groups;
    }
  }
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::stringstream text;
  text << in.rdbuf();
  return parse_proc_status_groups(text.str()).value_or(std::vector<gid_t>{});
}

struct Subscription {
  Clock::duration period;
  Clock::time_point next;
};

struct Client {
  int fd = -1;
  bool peer_known = false;
  PeerCredentials peer;
  std::string in;   // bytes received, not yet terminated by '\n'
  std::string out;  // bytes to send; out_off of them already sent
  std::size_t out_off = 0;
  bool closing = false;  // stop reading, flush what is queued, then close
  bool dead = false;
  std::optional<Subscription> sub;
  Clock::time_point last_input;

  std::size_t pending() const { return out.size() - out_off; }
};

}  // namespace

struct StatusServer::Impl {
  StatusServerOptions opt;
  JsonProvider status_provider;
  JsonProvider config_provider;
  CommandHandler command_handler;
  common::UnixListener listener;  // removes the socket file when it goes
  int wake_fd = -1;
  std::atomic<bool> stop_requested{false};
  std::vector<Client> clients;
  std::vector<pollfd> pfds;
  StatusServerCounters counters;

  explicit Impl(StatusServerOptions o) : opt(std::move(o)) {}

  ~Impl() {
    for (Client& c : clients) ::close(c.fd);
    if (wake_fd >= 0) ::close(wake_fd);
  }

  [[noreturn]] void fail(const std::string& what, int err) const {
    throw std::runtime_error("status socket " + opt.socket_path + ": " + what + ": " +
                             errno_text(err));
  }

  void start() {
    if (listener.listening()) throw std::logic_error("StatusServer::start() called twice");
    if (opt.max_clients == 0 || opt.max_line_bytes == 0 || opt.max_queue_bytes == 0) {
      throw std::invalid_argument("status socket " + opt.socket_path +
                                  ": max_clients, max_line_bytes and max_queue_bytes must be > 0");
    }
    if (opt.socket_path.empty() || opt.socket_path.size() > common::max_unix_socket_path()) {
      throw std::runtime_error("status socket path '" + opt.socket_path +
                               "' is empty or longer than " +
                               std::to_string(common::max_unix_socket_path()) + " bytes");
    }
    if (wake_fd < 0) wake_fd = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (wake_fd < 0) fail("eventfd()", errno);
    // Mode and group are set before anyone can connect.
    auto prepare = [this](const std::string& path) -> std::optional<std::string> {
      if (::chmod(path.c_str(), opt.socket_mode) != 0) {
        return std::string("chmod(): ") + errno_text(errno);
      }
      if (opt.control_gid && ::chown(path.c_str(), static_cast<uid_t>(-1), *opt.control_gid) != 0) {
        // Not fatal: root and the owner can still connect; members of the group cannot.
        spdlog::warn("status socket {}: cannot set group {}: {} (group members cannot connect)",
                     path, *opt.control_gid, errno_text(errno));
      }
      return std::nullopt;
    };
    bool removed_stale = false;
    const auto err = listener.listen(opt.socket_path, 64, prepare, &removed_stale);
    if (removed_stale) spdlog::info("status socket {}: removed stale socket file", opt.socket_path);
    if (err) throw std::runtime_error("status socket " + opt.socket_path + ": " + *err);
  }

  // --- output -------------------------------------------------------------------------

  // Queues a line; a client whose unsent output would exceed the bound is dropped, so one
  // slow reader can never grow our memory or hold anyone else up.
  void enqueue(Client& c, const std::string& line) {
    if (c.dead) return;
    if (c.pending() + line.size() > opt.max_queue_bytes) {
      ++counters.dropped_slow;
      spdlog::warn("status socket: dropping slow client pid {} ({} bytes unsent)", c.peer.pid,
                   c.pending());
      c.dead = true;
      return;
    }
    if (c.out_off > 0 && c.out_off >= c.out.size() / 2) {
      c.out.erase(0, c.out_off);
      c.out_off = 0;
    }
    c.out += line;
  }

  void flush(Client& c) {
    while (!c.dead && c.pending() > 0) {
      ssize_t n = ::send(c.fd, c.out.data() + c.out_off, c.pending(), MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n > 0) {
        c.out_off += static_cast<std::size_t>(n);
      } else if (n < 0 && errno == EINTR) {
        continue;
      } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        return;
      } else {
        c.dead = true;  // EPIPE/ECONNRESET: the client went away
      }
    }
    if (c.pending() == 0) {
      c.out.clear();
      c.out_off = 0;
      if (c.closing) c.dead = true;
    }
  }

  void reply_error(Client& c, const json& id, int code, std::string_view message) {
    ++counters.error_replies;
    enqueue(c, error_line(id, code, message));
  }

  // --- requests -----------------------------------------------------------------------

  static std::string known_list() {
    std::string s;
    for (const auto& m : known_methods()) s += (s.empty() ? "" : ", ") + m;
    return s;
  }

  void call_provider(Client& c, const Request& r, const JsonProvider& provider) {
    if (!provider) {
      reply_error(c, r.id, status_error::kUnavailable, "'" + r.method + "' is not available");
      return;
    }
    try {
      enqueue(c, result_line(r.id, provider()));
    } catch (const std::exception& ex) {
      reply_error(c, r.id, status_error::kInternalError, r.method + " failed: " + ex.what());
    }
  }

  void handle_request(Client& c, const Request& r) {
    ++counters.requests;
    if (r.method == "status") {
      call_provider(c, r, status_provider);
    } else if (r.method == "config") {
      call_provider(c, r, config_provider);
    } else if (r.method == "subscribe") {
      std::string why;
      auto hz = parse_subscribe_rate(r.params, opt.subscribe_rate, &why);
      if (!hz) {
        reply_error(c, r.id, status_error::kInvalidParams, why);
        return;
      }
      if (!status_provider) {
        reply_error(c, r.id, status_error::kUnavailable, "'status' is not available");
        return;
      }
      auto period =
          std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / *hz));
      c.sub = Subscription{period, Clock::now()};  // first push right after the reply
      enqueue(c, result_line(r.id, json{{"subscribed", true}, {"rate_hz", *hz}}));
    } else if (r.method == "unsubscribe") {
      c.sub.reset();
      enqueue(c, result_line(r.id, json{{"subscribed", false}}));
    } else if (is_control_method(r.method)) {
      if (!c.peer_known || !peer_may_control(c.peer, opt.control_gid)) {
        ++counters.denied;
        spdlog::warn("status socket: '{}' refused for uid {} pid {}", r.method, c.peer.uid,
                     c.peer.pid);
        reply_error(
            c, r.id, status_error::kPermissionDenied,
            "permission denied: '" + r.method + "' needs root or membership of the control group");
        return;
      }
      if (!command_handler) {
        reply_error(c, r.id, status_error::kUnavailable, "'" + r.method + "' is not available");
        return;
      }
      try {
        CommandResult res = command_handler(r.method, r.params, c.peer);
        if (res.is_error()) {
          reply_error(c, r.id, res.error_code(), res.error_message());
        } else {
          enqueue(c, result_line(r.id, res.result()));
        }
      } catch (const std::exception& ex) {
        reply_error(c, r.id, status_error::kInternalError, r.method + " failed: " + ex.what());
      }
    } else {
      reply_error(c, r.id, status_error::kMethodNotFound,
                  "unknown method '" + r.method + "' (known: " + known_list() + ")");
    }
  }

  void handle_line(Client& c, std::string_view line) {
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) return;  // blank: ignore
    ProtocolError err;
    if (auto req = parse_request(line, &err)) {
      handle_request(c, *req);
    } else {
      reply_error(c, err.id, err.code, err.message);
    }
  }

  void oversize(Client& c) {
    ++counters.dropped_oversize;
    reply_error(c, nullptr, status_error::kLineTooLong,
                "request line longer than " + std::to_string(opt.max_line_bytes) +
                    " bytes; closing connection");
    c.in.clear();
    c.closing = true;
    c.last_input = Clock::now();  // starts the closing grace
  }

  // Splits complete lines off the input; the unterminated tail stays for the next read.
  void process_input(Client& c) {
    std::size_t start = 0;
    while (!c.dead && !c.closing) {
      std::size_t nl = c.in.find('\n', start);
      if (nl == std::string::npos) break;
      if (nl - start > opt.max_line_bytes) {
        oversize(c);
        return;
      }
      handle_line(c, std::string_view(c.in).substr(start, nl - start));
      start = nl + 1;
    }
    if (c.closing || c.dead) return;
    c.in.erase(0, start);
    if (c.in.size() > opt.max_line_bytes) oversize(c);
  }

  void read_client(Client& c) {
    char buf[kReadChunk];
    // Bounded work per wake-up so one chatty client cannot starve the others.
    for (int round = 0; round < 4 && !c.dead && !c.closing; ++round) {
      ssize_t n = ::recv(c.fd, buf, sizeof(buf), MSG_DONTWAIT);
      if (n > 0) {
        c.last_input = Clock::now();
        c.in.append(buf, static_cast<std::size_t>(n));
        process_input(c);
      } else if (n == 0) {
        c.dead = true;  // orderly shutdown by the peer
      } else if (errno == EINTR) {
        continue;
      } else if (errno == EAGAIN || errno == EWOULDBLOCK) {
        return;
      } else {
        c.dead = true;
      }
    }
  }

  // --- connections --------------------------------------------------------------------

  void accept_clients() {
    for (int i = 0; i < kMaxAcceptsPerPoll; ++i) {
      int fd = listener.accept();
      if (fd < 0) {
        if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
          spdlog::warn("status socket: accept: {}", errno_text(errno));
        }
        return;
      }
      if (clients.size() >= opt.max_clients) {
        ++counters.rejected_full;
        std::string line =
            error_line(nullptr, status_error::kTooManyClients,
                       "too many clients (max " + std::to_string(opt.max_clients) + ")");
        (void)!::send(fd, line.data(), line.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        ::close(fd);
        continue;
      }
      Client c;
      c.fd = fd;
      c.last_input = Clock::now();
      ucred cred{};
      socklen_t len = sizeof(cred);
      if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &len) == 0) {
        c.peer_known = true;
        c.peer.pid = cred.pid;
        c.peer.uid = cred.uid;
        c.peer.gid = cred.gid;
        c.peer.groups = peer_groups(fd, cred.pid);
      }
      ++counters.accepted;
      clients.push_back(std::move(c));
    }
  }

  void push_subscriptions() {
    const Clock::time_point now = Clock::now();
    std::optional<std::string> line;  // built once, shared by every due subscriber
    bool provider_failed = false;
    for (Client& c : clients) {
      if (c.dead || c.closing || !c.sub || c.sub->next > now) continue;
      if (!line && !provider_failed) {
        try {
          line = notification_line("status", status_provider());
        } catch (const std::exception& ex) {
          provider_failed = true;
          spdlog::warn("status socket: status provider failed: {}", ex.what());
        }
      }
      if (line) enqueue(c, *line);
      c.sub->next += c.sub->period;
      if (c.sub->next <= now) c.sub->next = now + c.sub->period;  // late: skip, never burst
    }
  }

  // When an idle client is closed; a closing one gets a short grace to read its error line.
  std::optional<Clock::time_point> idle_deadline(const Client& c) const {
    if (c.dead) return std::nullopt;
    if (c.closing) return c.last_input + kClosingGrace;
    if (opt.idle_timeout_ms <= 0 || c.sub) return std::nullopt;
    return c.last_input + std::chrono::milliseconds(opt.idle_timeout_ms);
  }

  void close_idle() {
    const Clock::time_point now = Clock::now();
    for (Client& c : clients) {
      auto deadline = idle_deadline(c);
      if (deadline && now >= *deadline) {
        ++counters.closed_idle;
        c.dead = true;
      }
    }
  }

  int effective_timeout(int timeout_ms) const {
    const Clock::time_point now = Clock::now();
    auto consider = [&](Clock::time_point when) {
      auto wait = std::chrono::ceil<std::chrono::milliseconds>(when - now).count();
      int w = static_cast<int>(std::clamp<long long>(wait, 0, 60000));
      if (timeout_ms < 0 || w < timeout_ms) timeout_ms = w;
    };
    for (const Client& c : clients) {
      if (auto deadline = idle_deadline(c)) consider(*deadline);
      if (c.sub && !c.dead && !c.closing) consider(c.sub->next);
    }
    return timeout_ms;
  }

  void reap() {
    auto it = std::remove_if(clients.begin(), clients.end(), [](const Client& c) {
      if (c.dead) ::close(c.fd);
      return c.dead;
    });
    clients.erase(it, clients.end());
  }

  void poll_once(int timeout_ms) {
    if (!listener.listening()) throw std::logic_error("StatusServer::poll_once() before start()");
    pfds.clear();
    pfds.push_back({wake_fd, POLLIN, 0});
    pfds.push_back({listener.fd(), POLLIN, 0});
    for (const Client& c : clients) {
      short ev = c.closing ? short{0} : short{POLLIN};
      if (c.pending() > 0) ev = static_cast<short>(ev | POLLOUT);
      pfds.push_back({c.fd, ev, 0});
    }
    int n = ::poll(pfds.data(), static_cast<nfds_t>(pfds.size()), effective_timeout(timeout_ms));
    if (n < 0) {
      if (errno == EINTR) return;
      throw std::runtime_error("status socket: poll(): " + errno_text(errno));
    }
    if (pfds[0].revents & POLLIN) {
      std::uint64_t v = 0;
      (void)!::read(wake_fd, &v, sizeof(v));
    }
    // Clients first (indices match pfds), then accept: accepted ones join the next round.
    const std::size_t polled = pfds.size() - 2;
    for (std::size_t i = 0; i < polled; ++i) {
      Client& c = clients[i];
      const short re = pfds[i + 2].revents;
      if (re & POLLIN) read_client(c);
      if ((re & (POLLERR | POLLNVAL)) || ((re & POLLHUP) && !(re & POLLIN))) c.dead = true;
    }
    if (pfds[1].revents & POLLIN) accept_clients();
    push_subscriptions();
    close_idle();
    for (Client& c : clients) flush(c);
    reap();
  }
};

std::optional<gid_t> lookup_group_id(const std::string& name, std::string* error) {
  std::vector<char> buf(16384);
  group gr{};
  group* found = nullptr;
  int rc = ::getgrnam_r(name.c_str(), &gr, buf.data(), buf.size(), &found);
  while (rc == ERANGE && buf.size() < (1u << 20)) {
    buf.resize(buf.size() * 2);
    rc = ::getgrnam_r(name.c_str(), &gr, buf.data(), buf.size(), &found);
  }
  if (rc == 0 && found) return found->gr_gid;
  if (error) {
    *error = "group '" + name + "' " + (rc == 0 ? std::string("does not exist") : errno_text(rc));
  }
  return std::nullopt;
}

StatusServer::StatusServer(StatusServerOptions options)
    : impl_(std::make_unique<Impl>(std::move(options))) {}
StatusServer::~StatusServer() = default;

void StatusServer::set_status_provider(JsonProvider p) {
  impl_->status_provider = std::move(p);
}
void StatusServer::set_config_provider(JsonProvider p) {
  impl_->config_provider = std::move(p);
}
void StatusServer::set_command_handler(CommandHandler h) {
  impl_->command_handler = std::move(h);
}
void StatusServer::start() {
  impl_->start();
}
void StatusServer::poll_once(int timeout_ms) {
  impl_->poll_once(timeout_ms);
}

void StatusServer::run() {
  while (!impl_->stop_requested.load(std::memory_order_acquire)) impl_->poll_once(-1);
}

void StatusServer::stop() {
  impl_->stop_requested.store(true, std::memory_order_release);
  wake();
}

void StatusServer::wake() {
  if (impl_->wake_fd < 0) return;
  std::uint64_t one = 1;
  (void)!::write(impl_->wake_fd, &one, sizeof(one));
}

std::size_t StatusServer::client_count() const {
  return impl_->clients.size();
}
StatusServerCounters StatusServer::counters() const {
  return impl_->counters;
}
const std::string& StatusServer::socket_path() const {
  return impl_->opt.socket_path;
}

}  // namespace rigdrive::daemon
