// A small blocking client for the status socket with timeouts on every wait, used by the
// `rigdrive` CLI and the tests. Not for the daemon itself.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace rigdrive::daemon {

class StatusClientError : public std::runtime_error {
 public:
  enum class Kind { kConnect, kIo, kTimeout, kProtocol };
  StatusClientError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

class StatusClient {
 public:
  // Throws StatusClientError(kConnect) with a message naming the path.
  explicit StatusClient(const std::string& socket_path);
  ~StatusClient();
  StatusClient(const StatusClient&) = delete;
  StatusClient& operator=(const StatusClient&) = delete;

  void send_line(std::string_view line, int timeout_ms);  // '\n' is appended
  // Next line without its '\n'; nullopt on timeout; throws kIo when the server closed.
  std::optional<std::string> read_line(int timeout_ms);
  // Sends {"id":N,"method":..,"params":..} and returns the whole reply object with that id
  // (notifications in between are skipped). Throws kTimeout / kIo / kProtocol.
  nlohmann::json call(std::string_view method, const nlohmann::json& params, int timeout_ms);

  const std::string& socket_path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
  std::string buf_;
  long long next_id_ = 1;
};

}  // namespace rigdrive::daemon
