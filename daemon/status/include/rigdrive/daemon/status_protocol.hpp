// The status socket's wire protocol: newline-delimited JSON, one request per line,
// one reply per line with the request's id echoed (JSON-RPC-like, see docs/operations.md).
//   request:      {"id":1,"method":"status","params":{}}
//   result:       {"id":1,"result":{...}}
//   error:        {"id":1,"error":{"code":-32601,"message":"..."}}
//   notification: {"method":"status","params":{...}}   (pushed to subscribers, no id)
// Everything here is pure so it can be tested without sockets.
#pragma once

#include <sys/types.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace rigdrive::daemon {

// Error codes: the JSON-RPC 2.0 numbers where JSON-RPC has one, -320xx for ours.
namespace status_error {
inline constexpr int kParseError = -32700;        // line is not valid JSON
inline constexpr int kInvalidRequest = -32600;    // not an object, bad id/method/params type
inline constexpr int kMethodNotFound = -32601;    // method name unknown
inline constexpr int kInvalidParams = -32602;     // params of the wrong type or out of range
inline constexpr int kInternalError = -32603;     // a provider/handler threw
inline constexpr int kCommandFailed = -32000;     // the daemon refused (default handler error)
inline constexpr int kPermissionDenied = -32001;  // control method from an unauthorised peer
inline constexpr int kLineTooLong = -32002;       // no newline within max_line_bytes; closed
inline constexpr int kTooManyClients = -32003;    // max_clients reached; closed
inline constexpr int kUnavailable = -32004;       // no provider/handler installed for it
}  // namespace status_error

// Who is on the other end of a connection (SO_PEERCRED + supplementary groups).
struct PeerCredentials {
  pid_t pid = 0;
  uid_t uid = 0;
  gid_t gid = 0;
  std::vector<gid_t> groups;  // supplementary groups (may be empty if unknown)
};

struct Request {
  nlohmann::json id;  // number, string or null (absent)
  std::string method;
  nlohmann::json params;  // always an object (empty when absent)
};

struct ProtocolError {
  nlohmann::json id;  // the request's id when it could be read, else null
  int code = status_error::kInvalidRequest;
  std::string message;
};

// Parses one line (without its newline). Returns the request, or fills *error.
std::optional<Request> parse_request(std::string_view line, ProtocolError* error);

// Reply lines, each ending in '\n'. Invalid UTF-8 in strings is replaced, never thrown.
std::string result_line(const nlohmann::json& id, const nlohmann::json& result);
std::string error_line(const nlohmann::json& id, int code, std::string_view message);
std::string notification_line(std::string_view method, const nlohmann::json& params);

// Methods that change the drive (and sdo_read/sdo_write, commissioning over SDO); only
// authorised peers may call them.
bool is_control_method(std::string_view method);
// All methods the server knows, for error messages and the CLI.
const std::vector<std::string>& known_methods();

// Root is always allowed; otherwise the peer's primary or a supplementary group must be
// allowed_gid. No allowed_gid configured → only root.
bool peer_may_control(const PeerCredentials& peer, std::optional<gid_t> allowed_gid);

// Parses the "Groups:" line of /proc/<pid>/status text. nullopt if the line is missing.
std::optional<std::vector<gid_t>> parse_proc_status_groups(std::string_view status_text);

struct RateLimits {
  double min_hz = 0.1;
  double max_hz = 50.0;
  double default_hz = 1.0;
};
// subscribe's {"rate_hz": N}: absent → default; not a number or outside [min,max] → nullopt
// and *message says why.
std::optional<double> parse_subscribe_rate(const nlohmann::json& params, const RateLimits& limits,
                                           std::string* message);

}  // namespace rigdrive::daemon
