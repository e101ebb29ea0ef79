#include <charconv>
#include <cmath>
#include <rigdrive/daemon/status_protocol.hpp>

namespace rigdrive::daemon {
namespace {

using nlohmann::json;

// Replace bad UTF-8 rather than throw: a provider string must never kill the server.
std::string dump_line(const json& j) {
  std::string s = j.dump(-1, ' ', false, json::error_handler_t::replace);
  s.push_back('\n');
  return s;
}

bool valid_id(const json& id) {
  return id.is_null() || id.is_number() || id.is_string();
}

}  // namespace

std::optional<Request> parse_request(std::string_view line, ProtocolError* error) {
  ProtocolError e;
  json doc = json::parse(line.begin(), line.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) {
    e.code = status_error::kParseError;
    e.message = "malformed JSON";
  } else if (!doc.is_object()) {
    e.message = "request must be a JSON object";
  } else if (doc.contains("id") && !valid_id(doc["id"])) {
    e.message = "\"id\" must be a number, a string or null";
  } else {
    e.id = doc.value("id", json());
    auto m = doc.find("method");
    auto p = doc.find("params");
    if (m == doc.end()) {
      e.message = "missing \"method\"";
    } else if (!m->is_string()) {
      e.message = "\"method\" must be a string";
    } else if (p != doc.end() && !p->is_object() && !p->is_null()) {
      e.code = status_error::kInvalidParams;
      e.message = "\"params\" must be an object";
    } else {
      Request r;
      r.id = e.id;
      r.method = m->get<std::string>();
      r.params = (p == doc.end() || p->is_null()) ? json::object() : *p;
      return r;
    }
  }
  if (error) *error = std::move(e);
  return std::nullopt;
}

std::string result_line(const json& id, const json& result) {
  return dump_line(json{{"id", id}, {"result", result}});
}

std::string error_line(const json& id, int code, std::string_view message) {
  return dump_line(json{{"id", id}, {"error", {{"code", code}, {"message", message}}}});
}

std::string notification_line(std::string_view method, const json& params) {
  return dump_line(json{{"method", method}, {"params", params}});
}

bool is_control_method(std::string_view method) {
  return method == "arm" || method == "disarm" || method == "reset" || method == "save" ||
         method == "sdo_read" || method == "sdo_write";
}

const std::vector<std::string>& known_methods() {
  static const std::vector<std::string> kMethods{"status",   "subscribe", "unsubscribe", "config",
                                                 "arm",      "disarm",    "reset",       "save",
                                                 "sdo_read", "sdo_write"};
  return kMethods;
}

bool peer_may_control(const PeerCredentials& peer, std::optional<gid_t> allowed_gid) {
  if (peer.uid == 0) return true;
  if (!allowed_gid) return false;
  if (peer.gid == *allowed_gid) return true;
  for (gid_t g : peer.groups) {
    if (g == *allowed_gid) return true;
  }
  return false;
}

std::optional<std::vector<gid_t>> parse_proc_status_groups(std::string_view text) {
  constexpr std::string_view kKey = "Groups:";
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    if (line.substr(0, kKey.size()) == kKey) {
      std::vector<gid_t> groups;
      std::string_view rest = line.substr(kKey.size());
      const char* p = rest.data();
      const char* last = rest.data() + rest.size();
      while (p < last) {
        while (p < last && (*p == ' ' || *p == '\t')) ++p;
        if (p == last) break;
        gid_t g = 0;
        auto [next, ec] = std::from_chars(p, last, g);
        if (ec != std::errc()) return std::nullopt;  // garbage: trust nothing from it
        groups.push_back(g);
        p = next;
      }
      return groups;
    }
    pos = end + 1;
  }
  return std::nullopt;
}

std::optional<double> parse_subscribe_rate(const json& params, const RateLimits& limits,
                                           std::string* message) {
  auto it = params.find("rate_hz");
  if (it == params.end() || it->is_null()) return limits.default_hz;
  if (!it->is_number()) {
    if (message) *message = "\"rate_hz\" must be a number";
    return std::nullopt;
  }
  double hz = it->get<double>();
  if (!std::isfinite(hz) || hz < limits.min_hz || hz > limits.max_hz) {
    if (message) {
      *message = "\"rate_hz\" must be between " + json(limits.min_hz).dump() + " and " +
                 json(limits.max_hz).dump() + " (got " + it->dump() + ")";
    }
    return std::nullopt;
  }
  return hz;
}

}  // namespace rigdrive::daemon
