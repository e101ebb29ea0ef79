// Shared helpers for the status socket tests: a temp directory, a server running on its own
// thread with a fake provider/handler, and a raw client with timeouts (never hangs).
#pragma once

#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <rigdrive/daemon/status_server.hpp>
#include <string>
#include <thread>
#include <vector>

namespace rigdrive::daemon::test {

using nlohmann::json;

class TempDir {
 public:
  TempDir() {
    std::string tmpl = "/tmp/rigdrive-status-XXXXXX";
    char* p = ::mkdtemp(tmpl.data());
    if (!p) throw std::runtime_error("mkdtemp failed");
    path_ = p;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Connects with a timeout on every read; all failures are reported as empty results.
class RawClient {
 public:
  explicit RawClient(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof(a.sun_path) - 1);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
  }
  ~RawClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool connected() const { return connected_; }
  int fd() const { return fd_; }

  bool send_raw(const std::string& data) {
    std::size_t off = 0;
    while (off < data.size()) {
      ssize_t n = ::send(fd_, data.data() + off, data.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return false;
      off += static_cast<std::size_t>(n);
    }
    return true;
  }
  bool send_json(const json& j) { return send_raw(j.dump() + "\n"); }

  // nullopt on timeout or EOF (eof() tells which).
  std::optional<std::string> read_line(int timeout_ms = 5000) {
    auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string line = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return line;
      }
      auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                      deadline - std::chrono::steady_clock::now())
                      .count();
      if (left <= 0) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left)) <= 0) continue;
      char chunk[65536];
      ssize_t n = ::recv(fd_, chunk, sizeof(chunk), 0);
      if (n <= 0) {
        eof_ = true;
        return std::nullopt;
      }
      buf_.append(chunk, static_cast<std::size_t>(n));
    }
  }
  std::optional<json> read_json(int timeout_ms = 5000) {
    auto line = read_line(timeout_ms);
    if (!line) return std::nullopt;
    return json::parse(*line);
  }
  // The next reply that carries an id (skips pushed notifications).
  std::optional<json> read_reply(int timeout_ms = 5000) {
    for (;;) {
      auto j = read_json(timeout_ms);
      if (!j || j->contains("id")) return j;
    }
  }
  std::optional<json> call(const json& request) {
    if (!send_json(request)) return std::nullopt;
    return read_reply();
  }
  // Reads until the server closes (true) or the deadline passes (false).
  bool wait_eof(int timeout_ms = 10000) {
    auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char chunk[65536];
      ssize_t n = ::recv(fd_, chunk, sizeof(chunk), 0);
      if (n <= 0) return true;
    }
    return false;
  }
  bool eof() const { return eof_; }

 private:
  int fd_ = -1;
  bool connected_ = false;
  bool eof_ = false;
  std::string buf_;
};

// A real StatusServer on a temp socket, served by run() on its own thread. The fake status
// provider reports the server's own counters (read on the server thread, so race-free).
class ServerFixture : public ::testing::Test {
 protected:
  virtual void configure(StatusServerOptions& opt) { (void)opt; }
  virtual std::string payload() const { return ""; }

  void SetUp() override {
    StatusServerOptions opt;
    opt.socket_path = dir_.path() + "/rigdrive.sock";
    opt.max_line_bytes = 1024;
    configure(opt);
    path_ = opt.socket_path;
    server_ = std::make_unique<StatusServer>(opt);
    server_->set_status_provider([this] {
      std::uint64_t n = ++status_calls_;
      if (n == fail_status_at_) throw std::runtime_error("provider exploded");
      StatusServerCounters c = server_->counters();
      json j{{"state", "RUNNING"},
             {"fault_cause", nullptr},
             {"x", {0.001, -0.002, 3.0, 3.01}},
             {"theta_f_norm", 1.25},
             {"theta_g_norm", 0.5},
             {"uptime_s", 12.5},
             {"timing", {{"overruns", 0}, {"latency_max_us", 42}}},
             {"server", {{"dropped_slow", c.dropped_slow}, {"clients", server_->client_count()}}},
             {"n", n}};
      if (!payload().empty()) j["pad"] = payload();
      return j;
    });
    server_->set_config_provider([] { return json{{"bus", "vcan0"}, {"period_us", 1000}}; });
    server_->set_command_handler(
        [this](std::string_view method, const json& params, const PeerCredentials& peer) {
          std::lock_guard<std::mutex> lock(mu_);
          calls_.push_back(std::string(method));
          last_uid_ = peer.uid;
          if (method == "reset") {
            return CommandResult::fail(status_error::kCommandFailed, "fault cause still present");
          }
          if (method == "save" && params.contains("explode")) throw std::runtime_error("disk full");
          if (method == "sdo_read" || method == "sdo_write") return sdo_reply(method, params);
          return CommandResult::ok(json{{"done", method}});
        });
    server_->start();
    thread_ = std::thread([this] { server_->run(); });
  }

  void TearDown() override {
    if (server_) server_->stop();
    if (thread_.joinable()) thread_.join();
    server_.reset();
  }

  // A stand-in for the daemon's SDO service: index 0x1234 is aborted by the node, node
  // "encoder" is refused as a bad parameter, anything else succeeds.
  CommandResult sdo_reply(std::string_view method, const json& params) {
    last_params_ = params;
    if (params.value("node", json()) == "encoder")
      return CommandResult::fail(status_error::kInvalidParams, "value '300' does not fit u8");
    if (params.value("index", 0) == 0x1234)
      return CommandResult::fail(status_error::kCommandFailed,
                                 "drive (node 0x10): read 0x1234sub0: aborted by server: "
                                 "0x06020000 (object does not exist in the object dictionary)");
    const bool write = method == "sdo_write";
    return CommandResult::ok({{"node", "drive"},
                              {"node_id", 16},
                              {"object", "0x6060sub0 (Modes of operation)"},
                              {"type", "INTEGER8"},
                              {"value", write ? json(-3) : json(10)},
                              {"hex", write ? "FD" : "0A"},
                              {"operation", write ? "write" : "read"}});
  }
  json last_params() {
    std::lock_guard<std::mutex> lock(mu_);
    return last_params_;
  }

  std::vector<std::string> calls() {
    std::lock_guard<std::mutex> lock(mu_);
    return calls_;
  }

  TempDir dir_;
  std::string path_;
  std::unique_ptr<StatusServer> server_;
  std::thread thread_;
  std::atomic<std::uint64_t> status_calls_{0};
  std::atomic<std::uint64_t> fail_status_at_{0};
  std::mutex mu_;
  std::vector<std::string> calls_;
  json last_params_;
  uid_t last_uid_ = 12345;
};

}  // namespace rigdrive::daemon::test
