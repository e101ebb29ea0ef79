// The status socket server. Runs on the daemon's non-RT thread (never on the RT thread):
// either call poll_once() from your own loop or run() until stop(). stop()/wake() may be
// called from any thread. Callbacks are invoked on the thread that calls poll_once()/run().
//
// Sketch of use (daemon core):
//   rigdrive::daemon::StatusServerOptions opt;   // defaults: /run/rigdrive/rigdrive.sock, 0660
//   opt.control_gid = gid_of_configured_group;   // root may always control
//   rigdrive::daemon::StatusServer server(opt);
//   server.set_status_provider([&] { return snapshot_to_json(latest_snapshot()); });
//   server.set_config_provider([&] { return effective_config_json; });
//   server.set_command_handler([&](std::string_view m, const nlohmann::json& p,
//                                  const rigdrive::daemon::PeerCredentials& peer) {
//     if (m == "arm" && !can_arm()) return CommandResult::fail(status_error::kCommandFailed,
//     "...");
//     ...; return CommandResult::ok({{"state", "RUNNING"}});
//   });
//   server.start();            // throws std::runtime_error naming the path on failure
//   std::jthread t([&] { server.run(); });   ...   server.stop();
#pragma once

#include <sys/stat.h>
#include <sys/types.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <rigdrive/daemon/status_protocol.hpp>
#include <string>
#include <string_view>

namespace rigdrive::daemon {

inline constexpr const char* kDefaultSocketPath = "/run/rigdrive/rigdrive.sock";

struct StatusServerOptions {
  std::string socket_path = kDefaultSocketPath;
  mode_t socket_mode = 0660;
  // Group allowed to call arm/disarm/reset/save/sdo_read/sdo_write (root always may). The socket file is also
  // chown'ed to this group so its members can connect at all under mode 0660.
  std::optional<gid_t> control_gid;
  std::size_t max_clients = 32;
  std::size_t max_line_bytes = 64 * 1024;    // a request line longer than this closes the client
  std::size_t max_queue_bytes = 256 * 1024;  // unsent output per client; beyond it → dropped
  RateLimits subscribe_rate;                 // bounds for subscribe's rate_hz
  // A client that neither subscribed nor sent anything for this long is closed, so idle
  // connections cannot hold every slot. 0 disables.
  int idle_timeout_ms = 60 * 1000;
};

// The gid of a group name (e.g. status.control_group from the config), or nullopt with
// *error naming the group when it does not exist.
std::optional<gid_t> lookup_group_id(const std::string& name, std::string* error);

// What a command handler returns: a JSON result, or an error code + message for the client.
class CommandResult {
 public:
  static CommandResult ok(nlohmann::json result = nlohmann::json::object()) {
    CommandResult r;
    r.result_ = std::move(result);
    return r;
  }
  static CommandResult fail(int code, std::string message) {
    CommandResult r;
    r.error_code_ = code;
    r.message_ = std::move(message);
    return r;
  }
  bool is_error() const { return error_code_.has_value(); }
  int error_code() const { return error_code_.value_or(0); }
  const std::string& error_message() const { return message_; }
  const nlohmann::json& result() const { return result_; }

 private:
  CommandResult() = default;
  nlohmann::json result_ = nlohmann::json::object();
  std::optional<int> error_code_;
  std::string message_;
};

struct StatusServerCounters {
  std::uint64_t accepted = 0;
  std::uint64_t rejected_full = 0;     // refused: max_clients reached
  std::uint64_t dropped_slow = 0;      // output queue bound exceeded
  std::uint64_t dropped_oversize = 0;  // line longer than max_line_bytes
  std::uint64_t requests = 0;
  std::uint64_t error_replies = 0;
  std::uint64_t denied = 0;       // control methods refused for lack of authorisation
  std::uint64_t closed_idle = 0;  // closed after idle_timeout_ms without traffic
};

class StatusServer {
 public:
  using JsonProvider = std::function<nlohmann::json()>;
  // method is one of arm, disarm, reset, save, sdo_read, sdo_write; called only for authorised
  // peers.
  using CommandHandler = std::function<CommandResult(
      std::string_view method, const nlohmann::json& params, const PeerCredentials& peer)>;

  explicit StatusServer(StatusServerOptions options);
  ~StatusServer();  // closes every connection and removes the socket file
  StatusServer(const StatusServer&) = delete;
  StatusServer& operator=(const StatusServer&) = delete;

  void set_status_provider(JsonProvider provider);
  void set_config_provider(JsonProvider provider);
  void set_command_handler(CommandHandler handler);

  // Removes a stale socket file (only if it is a socket and nobody listens on it), binds,
  // sets the mode (and group), listens. Throws std::runtime_error naming the path.
  void start();
  // Waits up to timeout_ms (-1: until something happens) and serves what is ready, including
  // due subscription pushes. Never blocks on a client.
  void poll_once(int timeout_ms);
  // poll_once() until stop() is called.
  void run();
  // Thread-safe and async-signal-safe: makes run() return soon.
  void stop();
  // Thread-safe: makes a waiting poll_once() return early.
  void wake();

  // Not synchronised: call from the server's own thread (e.g. inside the status provider).
  std::size_t client_count() const;
  StatusServerCounters counters() const;
  const std::string& socket_path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rigdrive::daemon
